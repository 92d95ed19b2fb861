"""What the GAIL, AIRL and GCL recipes share: demo preparation, actor/critic, and the run around the loop.

Each recipe builds only what makes it that algorithm (its reward model, its loss and update, its reward
transform) and hands them to :func:`run_adversarial`, which owns the rest: the policy optimiser and GAE, the
collector, the checkpointer (everything a bitwise resume needs), the observation-statistics check on resume,
:class:`~torchrl_irl.trainers.adversarial.AdversarialTrainer`, and the final deterministic evaluation on the
env reward. :func:`finish_adversarial` logs the final evaluation and writes summary.json.
"""

from __future__ import annotations

import logging
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import torch
from tensordict import TensorDictBase
from tensordict.nn import ProbabilisticTensorDictSequential, TensorDictModule
from torchrl.data import TensorSpec
from torchrl.envs import EnvBase
from torchrl.objectives import ClipPPOLoss
from torchrl.objectives.value import GAE

from torchrl_irl.collectors import GymVectorCollector
from torchrl_irl.data import STEP_KEY, validate_demos
from torchrl_irl.data.validate import time_limit
from torchrl_irl.devices import module_device, resolve_device, to_device
from torchrl_irl.distributed import COLLECTOR_KINDS, make_torchrl_collector
from torchrl_irl.envs import NORM_KEY, ObsNormStats, env_horizon, parse_env_id
from torchrl_irl.eval import (
    RAW_RETURN_NOTE,
    BatchedEvaluator,
    EvalResult,
    gif_summary,
    render_episode,
    score_from_metadata,
)
from torchrl_irl.modules import policy_log_prob
from torchrl_irl.networks import is_discrete, make_actor, make_value
from torchrl_irl.objectives.trpo import TRPOLoss
from torchrl_irl.rewards.absorbing import AbsorbingState
from torchrl_irl.rewards.artefact import REWARD_DIR, export_reward, read_reward
from torchrl_irl.rewards.heatmap import colour_image, pendulum_reward_grid, pendulum_true_reward_grid
from torchrl_irl.rewards.transform import LearnedReward
from torchrl_irl.trainers.adversarial import AdversarialState, AdversarialTrainer, check_fixed_horizon
from torchrl_irl.trainers.common import GeneratorState, RunContext, write_summary
from torchrl_irl.trainers.updates import PPOUpdate, TRPOUpdate

logger = logging.getLogger(__name__)

__all__ = [
    "AdversarialRunResult",
    "RewardExport",
    "build_collector",
    "collector_from_config",
    "build_policy_update",
    "finish_adversarial",
    "log_pendulum_heatmaps",
    "make_absorbing_state",
    "make_actor_critic",
    "prepare_demos",
    "resolve_collector",
    "reward_model_action_args",
    "run_adversarial",
    "set_log_std",
]


COLLECTORS = ("auto", *COLLECTOR_KINDS)


def resolve_collector(kind: str, env_id: str) -> str:
    """``collector=auto`` (the default): ``"lean"`` (:class:`~torchrl_irl.trainers.adversarial.GymVectorCollector`,
    ~30× TorchRL's ``Collector`` on MuJoCo, exact resume) for gymnasium ids, ``"torchrl"`` (TorchRL's
    ``Collector`` over :func:`~torchrl_irl.envs.make_env`) for dm-control and anything else; any other kind of
    :data:`~torchrl_irl.distributed.COLLECTOR_KINDS` is taken as it is.

    Raises:
        ValueError: an unknown kind, or ``"lean"`` for an env the lean collector cannot step.
    """
    if kind not in COLLECTORS:
        raise ValueError(f"collector: expected one of {COLLECTORS}, got {kind!r}. Use collector=auto.")
    gym = parse_env_id(env_id)[0] == "gym"
    if kind == "auto":
        return "lean" if gym else "torchrl"
    if kind == "lean" and not gym:
        raise ValueError(
            f"collector=lean steps gymnasium envs only, got env={env_id!r}; use collector=auto (or torchrl)."
        )
    return kind


def make_absorbing_state(cfg: Any, episodes: TensorDictBase) -> AbsorbingState | None:
    """The absorbing state of a variable-horizon run (``allow_variable_horizon`` and ``absorbing_state``), else None.

    ``episodes`` are the selected demo episodes, whole (before ``subsample_every``): the expert's absorbing
    fraction is counted on them. The horizon is the env's time limit, the discount the policy optimiser's.
    """
    if not (cfg.allow_variable_horizon and cfg.absorbing_state):
        return None
    absorbing = AbsorbingState(env_horizon(cfg.env), discount=cfg.gamma)
    absorbing.observe_expert(episodes)
    logger.info(
        "absorbing state: horizon %d, expert absorbing fraction %.4f", absorbing.horizon, absorbing.expert_fraction
    )
    return absorbing


def prepare_demos(
    demos: TensorDictBase, env_id: str, probe_env: EnvBase, *, batch_size: int, subsampled: bool = False
) -> tuple[TensorDictBase, ObsNormStats]:
    """Validate ``demos`` against the env, drop their env reward (an IRL learner never reads it), and fit the
    frozen observation normaliser the agent's env and the demos share; ``observation_norm`` is written in place.
    """
    limit = time_limit(env_id)
    demos = validate_demos(
        demos,
        env=probe_env,
        source=f"{env_id} demos",
        batch_size=batch_size,
        max_episode_steps=limit,
        complete_episodes=not subsampled,  # a subsample of a set validated whole at load may drop the last step
    )
    demos = demos.exclude(("next", "reward"))
    obs_norm = ObsNormStats.from_observations(demos["observation"])
    obs_norm.apply(demos)  # observation_norm, root and next: the same statistics as the agent's env
    return demos, obs_norm


def set_log_std(actor: torch.nn.Module, value: float) -> bool:
    """Fill the state-independent log-std parameters of ``actor`` with ``value`` (the initial exploration).

    They are the ``state_independent_scale`` of tensordict's ``AddStateIndependentNormalScale`` (``exp``
    mapping), which :func:`~torchrl_irl.networks.make_actor` builds with ``state_dependent_scale=False``.
    Returns whether the actor had one (a discrete policy has none: nothing to set).
    """
    found = False
    with torch.no_grad():
        for name, param in actor.named_parameters():
            if name.endswith("state_independent_scale"):
                param.fill_(value)
                found = True
    return found


def make_actor_critic(
    cfg: Any, action_spec: TensorSpec, obs_dim: int, *, device: torch.device | str | None = None
) -> tuple[Any, TensorDictModule]:
    """The policy (state-independent log-std) and value network, both reading ``observation_norm``, on ``device``.

    ``cfg`` provides ``hidden_sizes`` and ``activation``.
    """
    actor = make_actor(
        action_spec,
        obs_dim,
        hidden_sizes=tuple(cfg.hidden_sizes),
        activation=cfg.activation,
        in_key=NORM_KEY,
        state_dependent_scale=False,
    )
    critic = make_value(obs_dim, hidden_sizes=tuple(cfg.hidden_sizes), in_key=NORM_KEY)
    return to_device(actor, device), to_device(critic, device)


def reward_model_action_args(action_spec: TensorSpec) -> tuple[int | None, int | None]:
    """``(action_dim, num_discrete_actions)`` for a reward model reading ``action``.

    Continuous: ``(dim, None)``; one-hot discrete: ``(n, None)`` (the one-hot vector is read as it is);
    integer-coded discrete: ``(None, n)`` (embedded as one-hot by the model).
    """
    if not is_discrete(action_spec):
        return action_spec.shape[-1], None
    n = int(action_spec.space.n)
    if action_spec.shape[-1:] == (n,):
        return n, None
    return None, n


@dataclass
class RewardExport:
    """What :func:`run_adversarial` needs to export the learned reward (``<run dir>/reward``, see
    :mod:`torchrl_irl.rewards.artefact`): the spec the reward network was built from and a one-line description."""

    network_spec: dict[str, Any]
    description: str


def reward_probe(demos: TensorDictBase, actor: Any, reward: Any, num: int = 64) -> TensorDictBase:
    """``num`` demo transitions spread over the set, with raw observations and every key an exported reward may
    read (``action_log_prob`` under ``actor``, ``("next","step_count")``): the probe stored beside the reward."""
    idx = torch.linspace(0, demos.shape[0] - 1, min(num, demos.shape[0])).long()
    rows = demos[idx]
    keys = ["observation", "action", STEP_KEY]
    keys += [("next", k) for k in ("observation", "terminated", "truncated", "done")]
    probe = rows.select(*keys).clone()
    probe.set(("next", "step_count"), (rows.get(STEP_KEY) + 1).reshape(-1, 1))
    with torch.no_grad():
        log_prob, _ = policy_log_prob(actor, rows.clone(), action_bound_eps=reward.action_bound_eps)
    probe.set(reward.log_prob_key, log_prob.reshape(-1, 1) if log_prob.ndim == 1 else log_prob)
    return probe if probe.device is None or probe.device.type == "cpu" else probe.cpu()  # stored device-agnostic


@dataclass
class AdversarialRunResult:
    """What :func:`run_adversarial` leaves: the loop's state and the final evaluation."""

    state: AdversarialState
    final: EvalResult
    normalized_score: float | None
    expert_return: float | None
    random_return: float | None
    frames_at_start: int


def run_adversarial(
    cfg: Any,
    run: RunContext,
    *,
    actor: Any,
    critic: TensorDictModule,
    obs_norm: ObsNormStats,
    demos: TensorDictBase,
    meta: dict | None,
    update: Any,
    reward: Any,
    policy_generator: torch.Generator,
    components: dict[str, Any],
    on_torchrl_resume: Callable[[], None] | None = None,
    reward_export: RewardExport | None = None,
) -> AdversarialRunResult:
    """Build the policy optimiser, collector and checkpointer, run the adversarial loop, evaluate.

    Args:
        cfg: the recipe config (``env``, ``seed``, ``policy_optimizer`` and its fields, ``gamma``,
            ``gae_lambda``, ``collector``, ``num_envs``, ``num_workers`` and ``ray_address`` (optional),
            ``frames_per_batch``, ``total_frames``,
            ``checkpoint_interval``, ``eval_interval``, ``eval_episodes``, ``final_eval_episodes``,
            ``allow_variable_horizon``, ``progress``).
        run: the run directory, logger and checkpointer factory.
        actor, critic: the policy and value network.
        obs_norm: the frozen statistics shared by the env and the demos; a resumed run must restore the same.
        demos: the expert demonstrations (no env reward).
        meta: the expert's metadata (``expert_return_mean``, ``random_return_mean``); ``None`` for a user's demos
            without returns (the score is then the raw return).
        update: the reward model's update (``reward_update`` of the trainer).
        reward: the learned-reward transform.
        policy_generator: the policy optimiser's minibatch generator (checkpointed).
        components: the algorithm's own checkpoint components (reward model, its optimiser, generators...).
        on_torchrl_resume: called when a collector other than ``lean`` resumes (episodes in progress restart).
        reward_export: when given, the learned reward is exported to ``<run dir>/reward`` at every checkpoint
            and at the end (:meth:`~torchrl_irl.rewards.transform.LearnedReward.from_run` loads it).
    """
    policy_update, policy_components = build_policy_update(
        cfg.policy_optimizer, actor, critic, cfg, generator=policy_generator
    )
    device = module_device(actor)
    gae = to_device(GAE(gamma=cfg.gamma, lmbda=cfg.gae_lambda, value_network=critic, average_gae=False), device)
    state = AdversarialState()
    lean = resolve_collector(cfg.collector, cfg.env) == "lean"

    def collector_for(kind: str, total: int, seed: int) -> Any:
        return collector_from_config(cfg, actor, kind=kind, obs_norm=obs_norm, total_frames=total, seed=seed)

    collector = collector_for("lean", cfg.total_frames, cfg.seed) if lean else None
    saved_norm = ObsNormStats.from_state_dict(obs_norm.state_dict())
    everything = {
        "actor": actor,
        "critic": critic,
        **components,
        "policy_generator": GeneratorState(policy_generator),
        "obs_norm": saved_norm,
        "state": state,
        **policy_components,
    }
    if lean:
        everything["collector"] = collector
    ckpt = run.checkpointer(cfg.checkpoint_interval, **everything)  # restores in place on resume=true
    if not (torch.equal(saved_norm.loc, obs_norm.loc) and torch.equal(saved_norm.scale, obs_norm.scale)):
        raise ValueError(
            "resume: the checkpoint's observation statistics differ from those of the demos selected now "
            "(env, num_demos, subsample_every or demo_root changed?); resume with the same settings."
        )
    if not lean:
        if state.frames:
            logger.warning(
                "collector=%s: resuming restarts the episodes in progress (not a bitwise resume).", cfg.collector
            )
            if on_torchrl_resume is not None:
                on_torchrl_resume()
        collector = collector_for(cfg.collector, max(cfg.total_frames - state.frames, 0), cfg.seed + state.frames)
    frames_at_start = state.frames
    if ("next", "terminated") in demos.keys(True) and check_fixed_horizon(
        demos.get(("next", "terminated")), where="the expert demos", allow_variable_horizon=cfg.allow_variable_horizon
    ):
        state.saw_termination = True

    expert_r = meta["expert_return_mean"] if meta is not None else None
    random_r = meta["random_return_mean"] if meta is not None else None
    evaluator = BatchedEvaluator(cfg.env, obs_norm=obs_norm)  # all episodes in lock-step

    def eval_fn() -> dict[str, float]:
        res = evaluator(actor, num_episodes=cfg.eval_episodes, seed=cfg.seed + 10_000)
        out = {"eval/return": res.mean_return}
        if meta is not None:
            out["eval/normalized_score"] = score_from_metadata(res.mean_return, meta)
        return out

    def export(frames: int) -> None:
        if reward_export is None:
            return
        probe = reward_probe(demos, actor, reward)  # log π of the policy as it is now, like the reward's
        export_reward(
            run.run_dir / REWARD_DIR,
            reward,
            network_spec=reward_export.network_spec,
            description=f"{reward_export.description}; {frames} env steps",
            obs_norm=obs_norm,
            probe=probe,
            env_id=cfg.env,
            frames=frames,
        )

    def checkpoint(frames: int) -> None:
        if ckpt.save(frames) is not None:
            export(frames)

    trainer = AdversarialTrainer(
        collector,
        reward_update=update,
        reward_transform=reward,
        value_estimator=gae,
        policy_update=policy_update,
        state=state,
        allow_variable_horizon=cfg.allow_variable_horizon,
        eval_fn=eval_fn,
        eval_interval=cfg.eval_interval,
        log_fn=run.log,
        checkpoint_fn=checkpoint,
        progress=cfg.progress,
        total_frames=cfg.total_frames,
        device=device,
    )
    trainer.train()
    collector.shutdown()
    ckpt.save(state.frames, force=True)
    export(state.frames)

    final = evaluator(actor, num_episodes=cfg.final_eval_episodes, seed=cfg.seed + 20_000)
    evaluator.close()
    if cfg.get("video"):  # a short deterministic episode as an animated image in TensorBoard (eval/video)
        frames = render_episode(actor, cfg.env, obs_norm=obs_norm, max_steps=cfg.video_max_steps or 200, seed=cfg.seed)
        run.logger.experiment.file_writer.add_summary(gif_summary("eval/video", frames), state.frames)
        logger.info("eval/video: %d frames written to TensorBoard", frames.shape[0])
    score = score_from_metadata(final.mean_return, meta)
    return AdversarialRunResult(state, final, score, expert_r, random_r, frames_at_start)


# --------------------------------------------------------------------------------------------------------------
# Config → objects
# --------------------------------------------------------------------------------------------------------------


def build_policy_update(
    kind: str,
    actor: ProbabilisticTensorDictSequential,
    critic: TensorDictModule,
    cfg: Any,
    *,
    generator: torch.Generator,
) -> tuple[PPOUpdate | TRPOUpdate, dict[str, Any]]:
    """The policy optimiser named by ``kind`` (``"ppo"`` or ``"trpo"``) and its checkpoint components.

    ``cfg`` provides the recipe fields: PPO -- ``clip_epsilon``, ``critic_coeff``, ``loss_critic_type``,
    ``normalize_advantage``, ``lr``, ``ppo_epochs``, ``minibatch_size``, ``max_grad_norm``, ``ppo_fast_path``;
    TRPO -- ``max_kl``, ``damping``, ``cg_iters``, ``backtrack_iters``, ``backtrack_coeff``,
    ``normalize_advantage``, ``loss_critic_type``, ``critic_lr``, ``critic_epochs``, ``critic_minibatch_size``.

    Both take ``entropy_coeff`` (optional, default 0; the GAIL and AIRL recipes' key): the policy entropy bonus
    (GAIL's λH(π)). For PPO a positive value turns on ClipPPOLoss's ``entropy_bonus`` (and so its TensorDict path
    instead of the tensor fast path), whose H is a one-sample estimate of the tanh-squashed policy's entropy (the
    TanhNormal has no closed form); for TRPO it is TRPOLoss's ``c_H · H``, the base Gaussian's analytic entropy.

    Raises:
        ValueError: for another ``kind``, or a negative ``entropy_coeff``.
    """
    entropy_coeff = float(cfg.get("entropy_coeff", 0.0))
    if entropy_coeff < 0:
        raise ValueError(f"entropy_coeff: expected >= 0 (a bonus on the policy entropy), got {entropy_coeff}.")
    if kind == "ppo":
        loss = ClipPPOLoss(
            actor,
            critic,
            clip_epsilon=cfg.clip_epsilon,
            entropy_bonus=entropy_coeff > 0,
            entropy_coeff=entropy_coeff,
            critic_coeff=cfg.critic_coeff,
            loss_critic_type=cfg.loss_critic_type,
            normalize_advantage=cfg.normalize_advantage,
        )
        to_device(loss, module_device(actor))  # the loss's own buffers (clip bounds, coefficients) beside the nets
        # fused: one kernel for all parameters (the same Adam update, far less per-step overhead on CPU).
        optimizer = torch.optim.Adam(loss.parameters(), lr=cfg.lr, fused=True)
        update = PPOUpdate(
            loss,
            optimizer,
            num_epochs=cfg.ppo_epochs,
            minibatch_size=cfg.minibatch_size,
            max_grad_norm=cfg.max_grad_norm,
            generator=generator,
            fast=cfg.ppo_fast_path,
            compile=cfg.get("ppo_compile", False),
        )
        return update, {"policy_loss": loss, "policy_optim": optimizer, "ppo": update}
    if kind == "trpo":
        loss = TRPOLoss(
            actor,
            critic,
            max_kl=cfg.max_kl,
            damping=cfg.damping,
            cg_iters=cfg.cg_iters,
            cg_residual_tol=cfg.get("cg_residual_tol", 1e-10),
            backtrack_iters=cfg.backtrack_iters,
            backtrack_coeff=cfg.backtrack_coeff,
            entropy_coeff=entropy_coeff,
            normalize_advantage=cfg.normalize_advantage,
            loss_critic_type=cfg.loss_critic_type,
        )
        to_device(loss, module_device(actor))
        optimizer = torch.optim.Adam(critic.parameters(), lr=cfg.critic_lr, fused=True)  # as PPO: one kernel
        update = TRPOUpdate(
            loss,
            optimizer,
            critic_epochs=cfg.critic_epochs,
            critic_minibatch_size=cfg.critic_minibatch_size,
            generator=generator,
        )
        return update, {"policy_loss": loss, "critic_optim": optimizer, "trpo": update}
    raise ValueError(f"policy_optimizer: expected 'ppo' or 'trpo', got {kind!r}.")


def collector_from_config(
    cfg: Any,
    actor: ProbabilisticTensorDictSequential,
    *,
    kind: str,
    obs_norm: ObsNormStats | None,
    total_frames: int,
    seed: int,
) -> GymVectorCollector | Any:
    """:func:`build_collector` with the recipe fields ``env``, ``num_envs``, ``frames_per_batch``, ``num_workers``
    (null: 1), ``ray_address`` and ``device`` read from ``cfg``; the kind, budget and seed vary between a fresh run
    and a resume.
    """
    return build_collector(
        kind,
        cfg.env,
        actor,
        obs_norm=obs_norm,
        num_envs=cfg.num_envs,
        frames_per_batch=cfg.frames_per_batch,
        total_frames=total_frames,
        seed=seed,
        num_workers=cfg.get("num_workers") or 1,
        ray_address=cfg.get("ray_address", None),
        device=resolve_device(cfg.get("device", "cpu")),
    )


def build_collector(
    kind: str,
    env_id: str,
    actor: ProbabilisticTensorDictSequential,
    *,
    obs_norm: ObsNormStats | None,
    num_envs: int,
    frames_per_batch: int,
    total_frames: int,
    seed: int,
    num_workers: int = 1,
    ray_address: str | None = None,
    device: torch.device | str | None = None,
) -> GymVectorCollector | Any:
    """The recipes' one collector choice (:mod:`torchrl_irl.distributed` has the table).

    ``kind="lean"``: a :class:`GymVectorCollector` (gymnasium ids; exact resume); ``"torchrl"``: TorchRL's
    ``Collector`` over ``make_env`` (a ``SerialEnv`` when ``num_envs > 1``; any env id); ``"multisync"``: TorchRL's
    ``MultiSyncCollector`` with ``num_workers`` processes; ``"ray"``: TorchRL's ``RayCollector`` with ``num_workers``
    Ray actors (local on 127.0.0.1, or the cluster at ``ray_address``); ``"auto"``: ``lean`` for gymnasium ids,
    ``torchrl`` for anything else (:func:`resolve_collector`). All yield ``[num_envs, T]`` TED batches; all but
    ``lean`` restart the episodes in progress on resume.

    ``total_frames`` is the run's total for ``"lean"`` (the collector checkpoints its own frame count) and the
    frames still to collect for the others. ``device`` is the learner's: the policy runs there and the batches are
    delivered there, the envs step on the CPU.
    """
    kind = resolve_collector(kind, env_id)
    if kind == "lean":
        return GymVectorCollector(
            env_id,
            actor,
            num_envs=num_envs,
            frames_per_batch=frames_per_batch,
            total_frames=total_frames,
            obs_norm=obs_norm,
            seed=seed,
            device=device,
        )
    if kind not in COLLECTOR_KINDS:
        raise ValueError(f"collector: expected one of {COLLECTOR_KINDS}, got {kind!r}.")
    return make_torchrl_collector(
        kind,
        env_id,
        actor,
        obs_norm=obs_norm,
        num_envs=num_envs,
        frames_per_batch=frames_per_batch,
        total_frames=total_frames,
        seed=seed,
        num_workers=num_workers,
        ray_address=ray_address,
        device=device,
    )


def log_pendulum_heatmaps(run: RunContext, step: int) -> None:
    """TensorBoard images of the exported reward over Pendulum's (θ, θ̇) plane (``reward/heatmap``; AIRL: its
    unshaped ``g``) beside the env's own reward (``reward/heatmap_true``); columns θ ∈ [−π, π], rows θ̇ from 8 to −8.
    """
    spec, _ = read_reward(run.run_dir)
    form = "g" if spec["network"]["builder"] == "AIRLRewardNet" else None
    reward = LearnedReward.from_run(run.run_dir, form=form, normalize="none")
    writer = run.logger.experiment
    writer.add_image("reward/heatmap", colour_image(pendulum_reward_grid(reward)), step)
    writer.add_image("reward/heatmap_true", colour_image(pendulum_true_reward_grid()), step)


def finish_adversarial(
    cfg: Any,
    run: RunContext,
    algo: str,
    argv: Sequence[str],
    demos: TensorDictBase,
    result: AdversarialRunResult,
    *,
    metrics: dict[str, float] | None = None,
    summary: dict[str, Any] | None = None,
) -> dict[str, Any]:
    """Log the final evaluation (+ ``metrics``), write summary.json (common fields + ``summary``), close the run."""
    res, state = result.final, result.state
    final = {"final/return": res.mean_return, "final/normalized_score": result.normalized_score}
    run.log({**final, **(metrics or {})}, state.frames)
    out = {
        "algo": algo,
        "env": cfg.env,
        "seed": cfg.seed,
        "policy_optimizer": cfg.policy_optimizer,
        "num_demos": cfg.num_demos,
        "demo_transitions": int(demos.shape[0]),
        "env_steps": state.frames,
        "env_steps_this_session": state.frames - result.frames_at_start,
        "batches": state.batches,
        "final_eval_return": res.mean_return,
        "final_eval_return_std": res.std_return,
        "final_eval_episodes": cfg.final_eval_episodes,
        "normalized_score": result.normalized_score,
        "expert_return_mean": result.expert_return,
        "random_return_mean": result.random_return,
        "eval_curve": state.eval_curve,
        "wall_time_s": state.wall_time_s,
        "env_steps_per_s": state.frames / max(state.wall_time_s, 1e-9),
        "stage_seconds": state.stage_seconds,
        "stage_cpu_seconds": state.stage_cpu_seconds,
        "saw_termination": state.saw_termination,
        "allow_variable_horizon": bool(cfg.get("allow_variable_horizon", False)),
        "command": f"python recipes/{algo}/train.py " + " ".join(argv),
        "demo_path": cfg.get("demo_path"),
        "collector": resolve_collector(cfg.collector, cfg.env),
        **(summary or {}),
    }
    if result.normalized_score is None:
        out["score_note"] = RAW_RETURN_NOTE
    if cfg.env == "Pendulum-v1" and (run.run_dir / REWARD_DIR).exists():
        log_pendulum_heatmaps(run, state.frames)
    write_summary(run.run_dir, out)
    run.close()
    logger.info(
        "%s %s: return %.1f ± %.1f, normalised score %s, %d env steps in %.0f s",
        algo.upper(),
        cfg.env,
        res.mean_return,
        res.std_return,
        "n/a (raw return)" if result.normalized_score is None else f"{result.normalized_score:.3f}",
        state.frames,
        state.wall_time_s,
    )
    return out
