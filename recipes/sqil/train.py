"""SQIL (Reddy et al. 2019, arXiv:1905.11108): soft RL with reward 1 on the demonstrations and 0 on the agent's rows.

    python recipes/sqil/train.py                                   # Pendulum-v1 (SAC), 1 demo
    python recipes/sqil/train.py env=CartPole-v1                   # discrete actions: soft Q-learning
    python recipes/sqil/train.py env=InvertedPendulum-v5           # terminations: absorbing states

Reads top to bottom: config → demos (validated; their env reward dropped; one frozen observation normaliser) → the
demos as replay rows (absorbing entries after terminations) → the balanced replay (every batch half demos labelled
1, half agent rows labelled 0) → SAC (continuous) or soft Q-learning (discrete) on it → the collector (lean for
gymnasium ids, TorchRL's for dm-control) →
:class:`~torchrl_irl.trainers.sqil.SQILTrainer` (collect → replay → update) → final deterministic evaluation on
the env reward → summary.json. SQIL learns no reward model: nothing is exported to ``<run dir>/reward``.
"""

from __future__ import annotations

from dataclasses import dataclass

from torchrl_irl.config import DataConfig, EnvConfig, EvalConfig, RunConfig, group
from torchrl_irl.config.offpolicy import OffPolicyCollectorConfig
from torchrl_irl.config.sqil import SQILLearnerConfig


@dataclass
class Config:
    env: EnvConfig = group(EnvConfig, id="Pendulum-v1")
    data: DataConfig = group(DataConfig, num_demos=1)
    collector: OffPolicyCollectorConfig = group(OffPolicyCollectorConfig, total_frames=6000, init_random_frames=500)
    learner: SQILLearnerConfig = group(SQILLearnerConfig, batch_size=128, hidden_sizes=[64, 64], lr=1e-3)
    eval: EvalConfig = group(EvalConfig, interval=1000, episodes=5, final_episodes=10)
    run: RunConfig = group(RunConfig, checkpoint_interval=1000)


if __name__ == "__main__":  # --help and bad overrides are answered before the heavy imports below
    from torchrl_irl.cli import preflight

    preflight(Config, prog="python recipes/sqil/train.py")

import logging

import torch

from torchrl_irl.config import load
from torchrl_irl.data import load_demo_source, select_episodes, subsample
from torchrl_irl.devices import resolve_device, to_device
from torchrl_irl.envs import ObsNormStats, make_env
from torchrl_irl.eval import BatchedEvaluator, score_from_metadata
from torchrl_irl.networks import is_discrete
from torchrl_irl.trainers import RunContext, run_cli, seed_everything, write_summary
from torchrl_irl.trainers.adversarial_recipe import prepare_demos
from torchrl_irl.trainers.base import TrainerHooks
from torchrl_irl.trainers.builders import build_offpolicy_collector, resolve_collector
from torchrl_irl.trainers.dac import check_same_obs_norm
from torchrl_irl.trainers.dac_data import dac_transitions, uniform_random_actor
from torchrl_irl.trainers.offpolicy import make_sac_learner, make_soft_q_learner
from torchrl_irl.trainers.sqil import SQILTrainer, make_sqil_replay, uniform_discrete_actor

logger = logging.getLogger("recipes.sqil")


def main(argv: list[str] | None = None) -> dict:
    # -- config and run directory --------------------------------------------------------------------------------
    argv = list(argv or [])
    cfg = load(Config, argv)
    env_id, seed, c, lc = cfg.env.id, cfg.env.seed, cfg.collector, cfg.learner
    device = resolve_device(cfg.run.device)  # the learner's; the envs step and the replays are stored on the CPU
    torch.set_num_threads(cfg.run.num_threads)
    seed_everything(seed)
    run = RunContext(cfg, "sqil")

    # -- demonstrations: first N episodes, validated, env reward dropped; as replay rows with absorbing entries --
    all_demos, meta = load_demo_source(env_id, demo_path=cfg.data.demo_path, root=cfg.data.demo_root)
    demos = select_episodes(all_demos, cfg.data.num_demos)
    demos = subsample(demos, cfg.data.subsample_every, generator=torch.Generator().manual_seed(seed))
    probe_env = make_env(env_id)
    action_spec = probe_env.action_spec_unbatched
    n_demo = round(lc.demo_fraction * lc.batch_size)
    subsampled = cfg.data.subsample_every > 1
    demos, obs_norm = prepare_demos(demos, env_id, probe_env, batch_size=n_demo, subsampled=subsampled)
    demo_rows = dac_transitions(demos, absorbing=lc.absorbing_state)

    # -- the balanced replay: half demos (reward 1), half agent rows (reward 0), labelled at sample time ---------
    replay = make_sqil_replay(demo_rows, lc.buffer_size, lc.batch_size, demo_fraction=lc.demo_fraction, device=device)

    # -- the learner on that replay: SAC (continuous) or soft Q-learning (discrete, policy softmax(Q/alpha)) -----
    obs_dim = probe_env.observation_spec["observation"].shape[-1]
    discrete = is_discrete(action_spec)
    common = {"hidden_sizes": lc.hidden_sizes, "gamma": lc.gamma, "tau": lc.tau, "lr": lc.lr, "device": device}
    if discrete:
        actor, update, parts = make_soft_q_learner(action_spec, obs_dim, replay, alpha=lc.soft_q_alpha, **common)
        warmup = uniform_discrete_actor(action_spec)
    else:
        sac = {"activation": lc.activation, "alpha_init": lc.alpha_init, "fast_path": lc.sac_fast_path}
        actor, update, parts = make_sac_learner(action_spec, obs_dim, replay, **sac, **common)
        warmup = uniform_random_actor(action_spec)

    # -- collector, evaluation, the trainer and its checkpoints (agent replay included: a bitwise resume) -------
    collector = build_offpolicy_collector(
        c.kind, env_id, actor, num_envs=c.num_envs, frames_per_batch=c.frames_per_batch, total_frames=c.total_frames,
        obs_norm=obs_norm, seed=seed, device=device,
    )  # fmt: skip
    evaluator = BatchedEvaluator(env_id, obs_norm=obs_norm)

    def evaluate() -> dict[str, float]:
        res = evaluator(actor, num_episodes=cfg.eval.episodes, seed=seed + 10_000)
        score = {} if meta is None else {"eval/normalized_score": score_from_metadata(res.mean_return, meta)}
        return {"eval/return": res.mean_return, **score}

    trainer = SQILTrainer(
        collector,
        replay=replay,
        update=update,
        actor=actor,
        warmup_actor=to_device(warmup, device),
        init_random_frames=c.init_random_frames,
        utd_ratio=lc.utd_ratio,
        absorbing=lc.absorbing_state,
        allow_variable_horizon=lc.allow_variable_horizon,
        hooks=TrainerHooks(evaluate, cfg.eval.interval, run.log, progress=cfg.run.progress),
    )
    saved_norm = ObsNormStats.from_state_dict(obs_norm.state_dict())
    ckpt = run.checkpointer(
        cfg.run.checkpoint_interval, **parts, agent_replay=replay.online_buffer, collector=collector,
        obs_norm=saved_norm, state=trainer,
    )  # fmt: skip
    check_same_obs_norm(saved_norm, obs_norm)  # a resumed run's demos are the run's
    frames_at_start = trainer.state.step
    trainer.hooks.checkpoint = ckpt.save
    result = trainer.train()
    collector.shutdown()
    ckpt.save(result.steps, force=True)

    # -- the final policy on the env's true reward; summary.json ------------------------------------------------
    final = evaluator(actor, num_episodes=cfg.eval.final_episodes, seed=seed + 20_000)
    evaluator.close()
    score = score_from_metadata(final.mean_return, meta)
    run.log({"final/return": final.mean_return, "final/normalized_score": score}, result.steps)
    st = trainer.state
    summary = {
        "algo": "sqil",
        "env": env_id,
        "seed": seed,
        "learner": "soft_q" if discrete else "sac",
        "collector": resolve_collector(c.kind, env_id),
        "num_demos": cfg.data.num_demos,
        "demo_transitions": int(demos.shape[0]),
        "env_steps": result.steps,
        "env_steps_this_session": result.steps - frames_at_start,
        "updates": st.updates,
        "absorbing_entries": st.absorbing_entries,
        "saw_termination": st.saw_termination,
        "final_eval_return": final.mean_return,
        "final_eval_return_std": final.std_return,
        "final_eval_episodes": cfg.eval.final_episodes,
        "normalized_score": score,
        "expert_return_mean": meta["expert_return_mean"] if meta is not None else None,
        "random_return_mean": meta["random_return_mean"] if meta is not None else None,
        "eval_curve": result.eval_curve,
        "wall_time_s": result.wall_time_s,
        "command": "python recipes/sqil/train.py " + " ".join(argv),
    }
    write_summary(run.run_dir, summary)
    run.close()
    shown = "n/a" if score is None else f"{score:.3f}"
    logger.info("SQIL %s: return %.1f ± %.1f, normalised score %s, %d env steps, %d updates in %.0f s",
                env_id, final.mean_return, final.std_return, shown, result.steps, st.updates, result.wall_time_s)  # fmt: skip
    return summary


if __name__ == "__main__":
    run_cli(main)
