"""DAgger: BC on the initial demos, then rounds of (β-mixture rollouts → expert labels → aggregate → BC).

    python recipes/dagger/train.py env=Pendulum-v1 num_demos=1 num_rounds=5 frames_per_round=1000

Ross, Gordon & Bagnell (2011), arXiv:1011.0686, Algorithm 3.1, as TorchRL parts: ``MixturePolicy`` acts in a
``Collector`` whose ``postproc`` is ``ExpertRelabel`` (one expert call per batch), ``AggregatedDataset`` keeps
D = D_0 ∪ D_1 ∪ ... with each row's round, ``BehaviorCloningLoss`` retrains on D, every round's policy is kept
and the best on validation is returned. Round 0 is plain BC on the same demos: the baseline, evaluated on
the same final episodes (``bc_*`` in summary.json).

Reads top to bottom: config → task (env, expert, demos, normaliser) → learner + loss → DAgger parts →
checkpointer → rounds (logged per round) → final evaluation → summary.json.
"""

from __future__ import annotations

if __name__ == "__main__":  # --help and bad overrides are answered before the heavy imports below
    from torchrl_irl.cli import preflight

    preflight(__file__)

import logging
from functools import partial
from pathlib import Path

import torch

from torchrl_irl.conditional import (
    COMMAND_KEY,
    POINT_MASS_ENV_ID,
    PointMassNavEnv,
    collect_command_demos,
    make_conditional_actor,
    make_scripted_expert,
    point_mass_env,
    success_rate_per_command,
)
from torchrl_irl.dagger import AggregatedDataset, ExpertRelabel, MixturePolicy, make_schedule
from torchrl_irl.dagger.rollouts import rollout_episodes
from torchrl_irl.data import (
    episode_returns,
    load_demo_source,
    load_expert,
    load_metadata,
    select_episodes,
    validate_demos,
)
from torchrl_irl.data.validate import time_limit
from torchrl_irl.devices import resolve_device, to_device
from torchrl_irl.envs import NORM_KEY, ObsNormStats, make_env
from torchrl_irl.eval import normalized_score
from torchrl_irl.networks import is_discrete, make_actor
from torchrl_irl.objectives import BehaviorCloningLoss
from torchrl_irl.trainers import GeneratorState, RunContext, load_config, run_cli, seed_everything, write_summary
from torchrl_irl.trainers.dagger import (
    DAGGER_COLLECTORS,
    DAggerState,
    PolicyArchive,
    agreement_rate,
    train_dagger,
    validate_policy,
)

logger = logging.getLogger("recipes.dagger")


def _check_config(cfg) -> None:
    resolve_device(cfg.device)  # checked before any work; main() moves the learner there
    if cfg.collector not in (None, *DAGGER_COLLECTORS):
        raise ValueError(
            f"collector: expected null (TorchRL's Collector in this process) or one of {DAGGER_COLLECTORS}, got "
            f"{cfg.collector!r}. Use collector=multisync num_workers=N for worker processes."
        )
    workers = cfg.num_workers or 1
    if cfg.num_workers is not None and cfg.collector != "multisync":
        raise ValueError(f"num_workers: set with collector=multisync only, got collector={cfg.collector!r}.")
    if cfg.env == POINT_MASS_ENV_ID and cfg.num_envs % workers:  # gymnasium ids: one env per worker
        raise ValueError(f"num_workers: expected a divisor of num_envs={cfg.num_envs}, got {workers}.")
    if cfg.num_demos < 1:
        raise ValueError(f"num_demos: DAgger starts from BC on >= 1 expert episode, got {cfg.num_demos}.")
    if cfg.total_frames is not None:
        if cfg.total_frames % cfg.frames_per_round:
            raise ValueError(
                f"total_frames={cfg.total_frames} is not a multiple of frames_per_round={cfg.frames_per_round}; "
                "DAgger collects whole rounds."
            )
        cfg.num_rounds = cfg.total_frames // cfg.frames_per_round
    if cfg.num_envs < 1 or cfg.frames_per_round % cfg.num_envs:
        raise ValueError(
            f"num_envs: expected >= 1 dividing frames_per_round={cfg.frames_per_round}, got {cfg.num_envs}."
        )
    if cfg.num_envs > 1 and cfg.env != POINT_MASS_ENV_ID:
        raise ValueError(
            f"num_envs: vectorised collection is for {POINT_MASS_ENV_ID} only; use num_envs=1 for {cfg.env}."
        )
    if cfg.selection not in ("return", "agreement"):
        raise ValueError(f"selection: expected 'return' or 'agreement', got {cfg.selection!r}.")
    if cfg.policy not in ("auto", "mlp", "branched"):
        raise ValueError(f"policy: expected 'auto', 'mlp' or 'branched', got {cfg.policy!r}.")


def main(argv: list[str] | None = None) -> dict:
    cfg = load_config(Path(__file__).with_name("config.yaml"), argv)
    _check_config(cfg)
    torch.set_num_threads(cfg.num_threads)
    seed_everything(cfg.seed)
    run = RunContext(cfg, "dagger")
    point_mass = cfg.env == POINT_MASS_ENV_ID

    # -- task: expert, initial demos D_0, expert/random returns -------------------------------------------------
    if point_mass:
        expert = make_scripted_expert()
        probe_env = PointMassNavEnv()
        demos = collect_command_demos(expert, cfg.num_demos, seed=cfg.seed + 10_000)
        returns_env = PointMassNavEnv((100,))
        expert_r = float(
            episode_returns(rollout_episodes(expert, returns_env, 100, max_steps=probe_env.horizon, seed=0)).mean()
        )
        random_r = float(
            episode_returns(rollout_episodes(None, returns_env, 100, max_steps=probe_env.horizon, seed=0)).mean()
        )
        max_steps = probe_env.horizon
    else:
        meta = load_metadata(cfg.env, cfg.demo_root, scoring=True)
        probe_env = make_env(cfg.env)
        expert = load_expert(cfg.env, root=cfg.demo_root, env=probe_env)
        # D_0: the shipped demos or the user's own (demo_path=); the labelling expert's returns score the learner
        # unless the user's directory has its own metadata.json
        all_demos, demo_meta = load_demo_source(cfg.env, demo_path=cfg.demo_path, root=cfg.demo_root)
        meta = demo_meta or meta
        demos = select_episodes(all_demos, cfg.num_demos)
        expert_r, random_r = meta["expert_return_mean"], meta["random_return_mean"]
        max_steps = cfg.max_episode_steps
    demos = validate_demos(demos, env=probe_env, source=f"{cfg.env} demos", max_episode_steps=time_limit(cfg.env))

    # One frozen normaliser (from D_0) for demos, every round's states and every env the learner acts in.
    obs_norm = ObsNormStats.from_observations(demos["observation"]) if cfg.normalize_obs else None
    if obs_norm is not None:
        obs_norm.apply(demos)
    in_key = NORM_KEY if obs_norm is not None else "observation"

    def env_factory(batch: int, seed: int):
        if point_mass:
            return point_mass_env(batch, seed=seed, obs_norm=obs_norm)
        return make_env(cfg.env, seed=seed, obs_norm=obs_norm)

    # collector=multisync: one worker's envs, built in its process (num_envs split over the workers)
    workers = cfg.num_workers or 1
    worker_env = (
        partial(point_mass_env, cfg.num_envs // workers, obs_norm=obs_norm)
        if point_mass
        else partial(make_env, cfg.env, obs_norm=obs_norm)
    )

    collect_env = env_factory(cfg.num_envs, cfg.seed)
    val_env = env_factory(cfg.val_episodes if point_mass else 1, cfg.seed + 1000)
    final_env = env_factory(cfg.final_eval_episodes if point_mass else 1, cfg.seed + 2000)

    # -- learner and BC loss on the expert's labels ------------------------------------------------------------
    action_spec = probe_env.action_spec
    obs_dim = probe_env.observation_spec["observation"].shape[-1]
    has_command = COMMAND_KEY in probe_env.observation_spec.keys()
    kind = ("branched" if has_command else "mlp") if cfg.policy == "auto" else cfg.policy
    if kind == "branched" and not has_command:
        raise ValueError(f"policy=branched needs a command in the observation; {cfg.env} has none. Use policy=mlp.")

    def make_learner():
        if kind == "branched":
            return make_conditional_actor(
                "branched",
                action_spec,
                obs_dim,
                probe_env.num_commands,
                hidden_sizes=tuple(cfg.hidden_sizes),
                head_sizes=tuple(cfg.head_sizes),
                in_key=in_key,
            )
        return make_actor(action_spec, obs_dim, hidden_sizes=tuple(cfg.hidden_sizes), in_key=in_key)

    device = resolve_device(cfg.device)  # the learner's: BC on the device; rollouts through a CPU copy of it
    actor, best_actor = to_device(make_learner(), device), to_device(make_learner(), device)
    loss = BehaviorCloningLoss(actor, loss_type=cfg.loss_type, entropy_coeff=cfg.entropy_coeff, l2_coeff=cfg.l2_coeff)
    loss = to_device(loss, device)
    optim = torch.optim.Adam(loss.parameters(), lr=cfg.lr)

    # -- DAgger parts ----------------------------------------------------------------------------------------
    relabel = ExpertRelabel(expert)
    loss.set_keys(action=relabel.out_key)
    keys = list(dict.fromkeys([*actor.in_keys, *relabel.in_keys]))
    dataset = AggregatedDataset(demos.shape[0] + cfg.num_rounds * cfg.frames_per_round, keys=keys)
    mixture = MixturePolicy(expert, actor, generator=torch.Generator().manual_seed(cfg.seed + 1))
    schedule = make_schedule(
        cfg.beta_schedule,
        beta=cfg.beta,
        start=cfg.beta_start,
        end=cfg.beta_end,
        num_rounds=cfg.num_rounds if cfg.beta_schedule == "linear" else None,
        p=cfg.beta_p,
    )
    discrete = is_discrete(action_spec)
    low = None if discrete else action_spec.space.low
    high = None if discrete else action_spec.space.high
    agreement = partial(agreement_rate, discrete=discrete, low=low, high=high, tol=cfg.agreement_tol)
    validate = partial(
        validate_policy,
        env=val_env,
        relabel=ExpertRelabel(expert),  # its own counters: validation labels are not training labels
        num_episodes=cfg.val_episodes,
        max_steps=max_steps,
        seed=cfg.seed + 1000,
        discrete=discrete,
        action_low=low,
        action_high=high,
        agreement_tol=cfg.agreement_tol,
        expert_return=expert_r,
        random_return=random_r,
    )

    # -- checkpoints (restored in place on resume=true) -------------------------------------------------------
    gen = torch.Generator().manual_seed(cfg.seed)
    state, archive = DAggerState(), PolicyArchive()
    components = {
        "loss": loss,
        "optim": optim,
        "dataset": dataset,
        "archive": archive,
        "state": state,
        "relabel": relabel,
        "sampler": GeneratorState(gen),
        "coins": GeneratorState(mixture.generator),
    }
    if obs_norm is not None:
        components["obs_norm"] = obs_norm
    ckpt = run.checkpointer(cfg.checkpoint_interval, **components)
    if state.round < 0:
        dataset.add(demos, round_index=0, label_from="action")

    policies_dir = run.run_dir / "policies"

    def on_round(i: int, metrics: dict) -> None:
        logged = {k.replace("validation/", "dagger/"): v for k, v in metrics.items()}
        run.log(logged, i)
        if "validation/normalized_score" in metrics:
            run.log(
                {"by_labelled_steps/normalized_score": metrics["validation/normalized_score"]}, state.labelled_steps
            )
        archive.save(policies_dir)
        ckpt.save(i + 1)
        logger.info(
            "round %d: β=%.2f, dataset %d, return %.1f, agreement %.2f",
            i,
            metrics.get("dagger/beta", 1.0),
            len(dataset),
            metrics["validation/return"],
            metrics["validation/agreement"],
        )

    train_dagger(
        loss,
        optim,
        dataset,
        mixture,
        relabel,
        collect_env,
        schedule,
        num_rounds=cfg.num_rounds,
        frames_per_round=cfg.frames_per_round,
        frames_per_batch=cfg.frames_per_batch,
        num_steps_initial=cfg.num_steps_initial,
        num_steps_per_round=cfg.num_steps_per_round,
        batch_size=cfg.batch_size,
        state=state,
        archive=archive,
        validate=validate,
        selection_key=cfg.selection,
        warm_start=cfg.warm_start,
        collect_seed=cfg.seed * 1_000_003,
        generator=gen,
        agreement_fn=agreement,
        callback=on_round,
        collector=cfg.collector or "torchrl",
        num_workers=workers,
        env_fn=worker_env,
    )
    ckpt.save(state.round + 1, force=True)

    # -- final evaluation of the policy chosen on validation, on other start states --------------------------
    def final_eval(module) -> tuple[float, float]:
        eps = rollout_episodes(module, final_env, cfg.final_eval_episodes, max_steps=max_steps, seed=cfg.seed + 2000)
        rets = episode_returns(eps)
        return float(rets.mean()), float(rets.std(unbiased=False)) if rets.numel() > 1 else 0.0

    archive.load_into(state.best_round, best_actor)
    ret, ret_std = final_eval(best_actor)
    score = normalized_score(ret, expert_r, random_r)
    run.log({"final/return": ret, "final/normalized_score": score}, state.round)
    summary = {
        "algo": "dagger",
        "env": cfg.env,
        "seed": cfg.seed,
        "num_demos": cfg.num_demos,
        "demo_transitions": int(demos.shape[0]),
        "num_rounds": cfg.num_rounds,
        "frames_per_round": cfg.frames_per_round,
        "beta_schedule": repr(schedule),
        "policy": kind,
        "labelled_steps": state.labelled_steps,
        "expert_calls": int(relabel.num_expert_calls),
        "env_steps": cfg.num_rounds * cfg.frames_per_round,
        "dataset_rounds": dataset.round_counts(),
        "best_round": state.best_round,
        "best_validation_score": state.best_score,
        "final_return_mean": ret,
        "final_return_std": ret_std,
        "normalized_score": score,
        "expert_return_mean": expert_r,
        "random_return_mean": random_r,
        "history": [
            {
                "round": int(h["dagger/round"]),
                "labelled_steps": int(h["dagger/labelled_steps"]),
                "dataset_size": int(h["dagger/dataset_size"]),
                "beta": h.get("dagger/beta"),
                "validation_return": h["validation/return"],
                "validation_normalized_score": h.get("validation/normalized_score"),
                "agreement": h["validation/agreement"],
                "agreement_collected": h.get("dagger/agreement_collected"),
            }
            for h in state.history
        ],
    }
    if cfg.eval_bc_baseline:
        bc_actor = archive.load_into(0, make_learner())
        bc_ret, bc_std = final_eval(bc_actor)
        summary.update(
            {
                "bc_final_return_mean": bc_ret,
                "bc_final_return_std": bc_std,
                "bc_normalized_score": normalized_score(bc_ret, expert_r, random_r),
            }
        )
    if point_mass:
        summary["success_per_command"] = success_rate_per_command(
            best_actor if obs_norm is None else _normalised(best_actor, obs_norm),
            num_episodes_per_command=cfg.final_eval_episodes,
            seed=cfg.seed + 3000,
        )
    summary["wall_time_s"] = run.elapsed()
    write_summary(run.run_dir, summary)
    run.close()
    logger.info(
        "DAgger %s: best round %d, return %.1f ± %.1f, normalised score %.3f (BC on the same demos: %s)",
        cfg.env,
        state.best_round,
        ret,
        ret_std,
        score,
        summary.get("bc_normalized_score"),
    )
    return summary


def _normalised(actor, obs_norm: ObsNormStats):
    """``actor`` preceded by the frozen normaliser (for evaluation helpers that build their own raw env)."""
    from tensordict.nn import TensorDictModule, TensorDictSequential

    norm = TensorDictModule(lambda x: (x - obs_norm.loc) / obs_norm.scale, in_keys=["observation"], out_keys=[NORM_KEY])
    return TensorDictSequential(norm, actor)


if __name__ == "__main__":
    run_cli(main)
