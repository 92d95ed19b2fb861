"""Behavioural cloning (BC) on the shipped expert demonstrations.

    python recipes/bc/train.py env=HalfCheetah-v5 num_demos=25

Reads top to bottom: config → demos (validated, split by episode) → shared observation normaliser → policy
→ BC loss → training with best-on-validation selection → evaluation → summary.json.
"""

from __future__ import annotations

if __name__ == "__main__":  # --help and bad overrides are answered before the heavy imports below
    from torchrl_irl.cli import preflight

    preflight(__file__)

import logging
from pathlib import Path

import torch

from torchrl_irl.data import load_demo_source, select_episodes, subsample, validate_demos
from torchrl_irl.data.validate import time_limit
from torchrl_irl.devices import resolve_device, to_device
from torchrl_irl.envs import NORM_KEY, ObsNormStats, make_env
from torchrl_irl.eval import RAW_RETURN_NOTE, BatchedEvaluator, score_from_metadata
from torchrl_irl.networks import make_actor
from torchrl_irl.objectives import BehaviorCloningLoss
from torchrl_irl.trainers import GeneratorState, RunContext, load_config, run_cli, seed_everything, write_summary
from torchrl_irl.trainers.bc import BCState, split_episodes, train_bc

logger = logging.getLogger("recipes.bc")


def main(argv: list[str] | None = None) -> dict:
    cfg = load_config(Path(__file__).with_name("config.yaml"), argv)
    device = resolve_device(cfg.device)  # the learner's; the evaluation envs step on the CPU
    torch.set_num_threads(cfg.num_threads)
    seed_everything(cfg.seed)
    run = RunContext(cfg, "bc")
    # Shipped expert demos, or the user's own (demo_path=; meta None without metadata.json: raw-return scores).
    all_demos, meta = load_demo_source(cfg.env, demo_path=cfg.demo_path, root=cfg.demo_root)

    # Demonstrations: first N episodes, split by episode, validated against the env.
    demos = select_episodes(all_demos, cfg.num_demos)
    gen = torch.Generator().manual_seed(cfg.seed)
    train, val = split_episodes(demos, cfg.val_fraction, generator=gen)
    train = subsample(train, cfg.subsample_every, generator=gen)
    probe_env = make_env(cfg.env)
    train = validate_demos(
        train,
        env=probe_env,
        source=f"{cfg.env} demos",
        batch_size=cfg.batch_size,
        max_episode_steps=time_limit(cfg.env),
    )

    # One frozen normaliser for demos and env: the policy reads `observation_norm` in both.
    obs_norm = ObsNormStats.from_observations(train["observation"]) if cfg.normalize_obs else None
    in_key = NORM_KEY if obs_norm is not None else "observation"
    if obs_norm is not None:
        obs_norm.apply(train)
        if val is not None:
            obs_norm.apply(val)
    train, val = to_device(train, device), to_device(val, device)  # once, validated and normalised on the CPU
    evaluator = BatchedEvaluator(cfg.env, obs_norm=obs_norm)  # all episodes in lock-step

    obs_dim = probe_env.observation_spec["observation"].shape[-1]
    actor = make_actor(probe_env.action_spec, obs_dim, hidden_sizes=tuple(cfg.hidden_sizes), in_key=in_key)
    best_actor = make_actor(probe_env.action_spec, obs_dim, hidden_sizes=tuple(cfg.hidden_sizes), in_key=in_key)
    actor, best_actor = to_device(actor, device), to_device(best_actor, device)
    loss = BehaviorCloningLoss(actor, loss_type=cfg.loss_type, entropy_coeff=cfg.entropy_coeff, l2_coeff=cfg.l2_coeff)
    loss = to_device(loss, device)
    optim = torch.optim.Adam(loss.parameters(), lr=cfg.lr)
    state = BCState()
    components = {
        "loss": loss,
        "best_actor": best_actor,
        "optim": optim,
        "state": state,
        "sampler": GeneratorState(gen),
    }
    if obs_norm is not None:
        components["obs_norm"] = obs_norm
    ckpt = run.checkpointer(cfg.checkpoint_interval, **components)

    expert_r = meta["expert_return_mean"] if meta is not None else None
    random_r = meta["random_return_mean"] if meta is not None else None

    def on_validation(step: int, metrics: dict) -> None:
        if step % cfg.eval_interval == 0:
            res = evaluator(actor, num_episodes=cfg.eval_episodes, seed=cfg.seed + 1000)
            metrics["eval/return"] = res.mean_return
            metrics["eval/normalized_score"] = score_from_metadata(res.mean_return, meta)
        run.log(metrics, step)
        ckpt.save(step)

    train_bc(
        loss,
        train,
        val,
        optim,
        num_steps=cfg.num_steps,
        batch_size=cfg.batch_size,
        state=state,
        best_actor=best_actor,
        val_interval=cfg.val_interval,
        select_metric=cfg.select_metric,
        callback=on_validation,
        generator=gen,
    )
    ckpt.save(state.step, force=True)

    res = evaluator(best_actor, num_episodes=cfg.final_eval_episodes, seed=cfg.seed + 2000)
    evaluator.close()
    score = score_from_metadata(res.mean_return, meta)
    run.log({"final/return": res.mean_return, "final/normalized_score": score}, state.step)
    summary = {
        "algo": "bc",
        "env": cfg.env,
        "seed": cfg.seed,
        "num_demos": cfg.num_demos,
        "demo_transitions": int(train.shape[0]),
        "steps": state.step,
        "best_step": state.best_step,
        "select_metric": cfg.select_metric,
        "best_val_loss": state.best_val_loss if val is not None else None,
        "final_return_mean": res.mean_return,
        "final_return_std": res.std_return,
        "normalized_score": score,
        "expert_return_mean": expert_r,
        "random_return_mean": random_r,
        "env_steps": 0,  # BC never interacts with the env while learning
        "wall_time_s": run.elapsed(),
        "demo_path": cfg.demo_path,
    }
    if score is None:
        summary["score_note"] = RAW_RETURN_NOTE
    write_summary(run.run_dir, summary)
    run.close()
    shown = "n/a (raw return)" if score is None else f"{score:.3f}"
    logger.info("BC %s: return %.1f ± %.1f, normalised score %s", cfg.env, res.mean_return, res.std_return, shown)
    return summary


if __name__ == "__main__":
    run_cli(main)
