"""A fresh policy trained on a learned reward alone, evaluated on the true reward of the (possibly changed) env.

    python recipes/airl/train.py state_only=true log_dir=runs/src
    python recipes/reward_transfer/train.py reward_from=runs/src/airl_Pendulum-v1_seed0 reward_form=g
    python recipes/reward_transfer/train.py reward_from=runs/src/airl_Pendulum-v1_seed0 reward_form=g \
        dynamics=m=2.0 entropy_alpha=0.1

The re-use and transfer experiments of AIRL (Fu, Luo & Levine 2018, arXiv:1710.11248, §7.2): the reward a finished
GAIL / AIRL / DAC / GCL run exported (``<run dir>/reward/``, :meth:`~torchrl_irl.rewards.transform.LearnedReward.from_run`)
relabels every batch before GAE, and a policy trained from scratch (TRPO or PPO, the same
:func:`~torchrl_irl.trainers.adversarial_recipe.build_policy_update` as the IRL recipes) climbs it. The reward is
the artefact's, recomputed on each batch from the raw observations; the env's reward is moved to
``("next","env_reward")`` and read only for evaluation and ``train/episode_return``. Without ``reward_from`` the
recipe refuses to run (``recipes/trpo`` trains on the env reward).

``dynamics=`` changes the physics of the env the new policy lives in (:func:`torchrl_irl.envs.parse_dynamics`:
Pendulum-v1's ``m``/``l``/``g``, a MuJoCo body's mass, a disabled joint): the transfer setting. ``entropy_alpha``
trains with MaxEnt RL on the learned reward, ``r − α log π(a|s)`` -- the soft objective under which AIRL's reward
is recovered (form ``airl`` already is ``f − log π``, α = 1).

Writes TensorBoard events, rotated checkpoints and ``summary.json`` (final deterministic evaluation return on the
true reward, expert-normalised when the env is the shipped expert's with unchanged dynamics, env steps, wall time)
under ``<log_dir>/reward_transfer_<env>_seed<seed>/``. Resumable with ``resume=true`` (bitwise with the lean
collector).
"""

from __future__ import annotations

if __name__ == "__main__":  # --help and bad overrides are answered before the heavy imports below
    from torchrl_irl.cli import preflight

    preflight(__file__)

import logging
from pathlib import Path

import torch
from torchrl.objectives.value import GAE

from torchrl_irl.data import load_metadata
from torchrl_irl.devices import resolve_device, to_device
from torchrl_irl.envs import dynamics_env_id, make_env
from torchrl_irl.eval import BatchedEvaluator, normalized_score
from torchrl_irl.networks import make_actor, make_value
from torchrl_irl.rewards.transform import LearnedReward
from torchrl_irl.trainers import GeneratorState, RunContext, load_config, run_cli, seed_everything, write_summary
from torchrl_irl.trainers.adversarial_recipe import build_collector, build_policy_update, resolve_collector, set_log_std
from torchrl_irl.trainers.onpolicy import run_onpolicy_loop

logger = logging.getLogger("recipes.reward_transfer")

ENV_REWARD_KEYS = ("reward", ("next", "reward"), "env_reward", ("next", "env_reward"))


def load_transfer_reward(cfg) -> LearnedReward:
    """The learned reward of ``cfg.reward_from`` as a transform; refuses a missing one or one reading the env reward."""
    if not cfg.reward_from:
        raise ValueError(
            "reward_from: this recipe trains on a learned reward alone and needs the run directory of a finished "
            "GAIL / AIRL / DAC / GCL run (reward_from=runs/airl_Pendulum-v1_seed0), got null. To train on the env's own "
            "reward use recipes/trpo/train.py."
        )
    normalize = None if cfg.reward_normalize == "artefact" else cfg.reward_normalize
    learned = LearnedReward.from_run(cfg.reward_from, form=cfg.reward_form, normalize=normalize)
    reads = {k if isinstance(k, str) else tuple(k) for k in learned._needed}
    if reads & set(ENV_REWARD_KEYS):
        raise ValueError(
            f"reward_from={cfg.reward_from}: the exported reward reads the env's reward ({sorted(map(str, reads))}); "
            "a transferred policy must never see it. Export a reward of observations and actions only."
        )
    trained_on = (learned.artefact or {}).get("env_id")
    if trained_on is not None and trained_on != cfg.env:
        raise ValueError(
            f"env: the reward at {cfg.reward_from} was learned on {trained_on!r}, got env={cfg.env}. Pass "
            f"env={trained_on} (and dynamics=... to change its physics)."
        )
    if cfg.entropy_alpha > 0 and learned.form == "airl":
        raise ValueError(
            f"entropy_alpha={cfg.entropy_alpha}: form 'airl' (f − log π) already is the soft reward with α = 1; use "
            "entropy_alpha=0 with it, or reward_form=g / f with entropy_alpha > 0."
        )
    return learned


def main(argv: list[str]) -> dict:
    # -- config -------------------------------------------------------------------------------------------------
    cfg = load_config(Path(__file__).with_name("config.yaml"), argv)
    device = resolve_device(cfg.device)  # the learner's (policy, critic, GAE, the learned reward); envs: the CPU
    if cfg.frames_per_batch % cfg.num_envs:
        raise ValueError(f"frames_per_batch ({cfg.frames_per_batch}) must be a multiple of num_envs ({cfg.num_envs}).")
    if cfg.entropy_alpha < 0:
        raise ValueError(f"entropy_alpha: expected >= 0 (MaxEnt RL temperature), got {cfg.entropy_alpha}.")
    torch.set_num_threads(cfg.num_threads)
    seed_everything(cfg.seed)
    learned = to_device(load_transfer_reward(cfg), device)  # validated on the CPU, then moved once
    env_id = dynamics_env_id(cfg.env, cfg.dynamics)  # cfg.env itself when dynamics is empty
    kind = resolve_collector(cfg.collector, env_id)
    logger.info("training on the reward of %s: %s (form %r)", cfg.reward_from, learned.description, learned.form)

    # -- networks and the policy update ---------------------------------------------------------------------------
    probe_env = make_env(env_id)
    obs_dim = probe_env.observation_spec["observation"].shape[-1]
    actor = make_actor(
        probe_env.action_spec_unbatched,
        obs_dim,
        hidden_sizes=tuple(cfg.hidden_sizes),
        activation=cfg.activation,
        state_dependent_scale=False,
    )
    probe_env.close()
    set_log_std(actor, cfg.init_log_std)
    actor = to_device(actor, device)
    critic = to_device(make_value(obs_dim, hidden_sizes=tuple(cfg.hidden_sizes)), device)
    policy_generator = torch.Generator().manual_seed(cfg.seed + 2)
    update, update_components = build_policy_update(
        cfg.policy_optimizer, actor, critic, cfg, generator=policy_generator
    )
    gae = to_device(GAE(gamma=cfg.gamma, lmbda=cfg.gae_lambda, value_network=critic, average_gae=False), device)
    evaluator = BatchedEvaluator(env_id)  # the true reward of the env the policy lives in

    def collector_for(total: int, seed: int):
        return build_collector(
            kind,
            env_id,
            actor,
            obs_norm=None,
            num_envs=cfg.num_envs,
            frames_per_batch=cfg.frames_per_batch,
            total_frames=total,
            seed=seed,
            device=device,  # the policy runs there and the batches arrive there
        )

    # -- run directory, checkpoints (restored in place on resume=true) ------------------------------------------
    run = RunContext(cfg, "reward_transfer")
    progress = {"frames": 0, "batches": 0, "wall_time_s": 0.0, "eval_curve": []}
    lean = kind == "lean"
    collector = collector_for(cfg.total_frames, cfg.seed) if lean else None
    components = {
        "actor": actor,
        "critic": critic,
        **update_components,
        "learned_reward": learned,  # its running normalisation statistics
        "policy_generator": GeneratorState(policy_generator),
        "progress": progress,
    }
    if lean:
        components["collector"] = collector
    ckpt = run.checkpointer(cfg.checkpoint_interval, **components)
    start_frames, start_wall = progress["frames"], progress["wall_time_s"]
    if not lean:  # a resumed run restarts its episodes, with new reset seeds (never replays the first ones)
        collector = collector_for(max(cfg.total_frames - start_frames, 0), cfg.seed + start_frames)

    # -- loop: collect -> relabel with the learned reward -> GAE -> policy step ---------------------------------
    def relabel(batch):
        batch = learned(batch)  # ("next","reward") := the artefact's reward; the env's moves to ("next","env_reward")
        if cfg.entropy_alpha > 0:  # MaxEnt RL: the soft reward r − α log π(a|s) of the collecting (= current) policy
            log_prob = batch["action_log_prob"].reshape(batch["next", "reward"].shape)
            batch["next", "reward"] = batch["next", "reward"] - cfg.entropy_alpha * log_prob
        return batch

    run_onpolicy_loop(
        collector=collector,
        relabel=relabel,
        gae=gae,
        update=update,
        actor=actor,
        evaluator=evaluator,
        run=run,
        ckpt=ckpt,
        progress=progress,
        start_wall=start_wall,
        total_frames=cfg.total_frames,
        eval_interval=cfg.eval_interval,
        eval_episodes=cfg.eval_episodes,
        seed=cfg.seed,
        device=device,
        desc=f"transfer {env_id}",
        show_progress=cfg.progress,
    )

    # -- final evaluation (true reward) and summary -------------------------------------------------------------
    res = evaluator(actor, num_episodes=cfg.final_eval_episodes, seed=cfg.seed + 20_000)
    evaluator.close()
    score, expert = None, None
    if not cfg.dynamics:  # the shipped expert is a reference for the unchanged env only
        try:
            meta = load_metadata(cfg.env, scoring=True)
        except FileNotFoundError:
            meta = None
        if meta is not None:
            expert = meta["expert_return_mean"]
            score = normalized_score(res.mean_return, expert, meta["random_return_mean"])
    wall = start_wall + run.elapsed()
    summary = {
        "env": cfg.env,
        "env_id": env_id,
        "dynamics": cfg.dynamics,
        "algo": "reward_transfer",
        "policy_optimizer": cfg.policy_optimizer,
        "seed": cfg.seed,
        "collector": kind,
        "env_steps": progress["frames"],
        "env_steps_this_session": progress["frames"] - start_frames,
        "policy_steps": progress["batches"],
        "final_eval_return": res.mean_return,
        "final_eval_return_std": res.std_return,
        "final_eval_episodes": cfg.final_eval_episodes,
        "normalized_score": score,
        "expert_return": expert,
        "eval_curve": progress["eval_curve"],
        "wall_time_s": wall,
        "env_steps_per_s": progress["frames"] / max(wall, 1e-9),
        "command": "python recipes/reward_transfer/train.py " + " ".join(argv),
        "reward_from": cfg.reward_from,
        "reward_form": learned.form,
        "reward_description": learned.description,
        "entropy_alpha": cfg.entropy_alpha,
    }
    write_summary(run.run_dir, summary)
    run.close()
    logger.info("summary: %s", summary)
    return summary


if __name__ == "__main__":
    run_cli(main)
