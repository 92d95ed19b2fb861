"""Behavioural cloning (BC) on the shipped expert demonstrations.

    python recipes/bc/train.py env=HalfCheetah-v5 num_demos=25

Reads top to bottom: config → demos (validated, split by episode) → shared observation normaliser → policy
→ BC loss → trainer (best-on-validation selection) → evaluation of the selected policy → summary.json.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Literal

from torchrl_irl.config import DataConfig, EnvConfig, EvalConfig, RunConfig, group, option


@dataclass
class OptimConfig:
    """The BC objective and its minibatch SGD (natural budget: gradient steps)."""

    num_steps: int = option(10000, "gradient steps of the whole run")
    batch_size: int = option(256, "rows per gradient step, drawn uniformly")
    lr: float = option(1.0e-3, "Adam step size")
    loss_type: Literal["auto", "nll", "cross_entropy", "mse"] = option("auto", "auto: nll (continuous), cross-entropy")
    entropy_coeff: float = option(1.0e-3, "policy entropy bonus")
    l2_coeff: float = option(0.0, "weight decay on the policy")
    val_fraction: float = option(0.2, "fraction of episodes held out for best-on-validation selection")
    val_interval: int = option(500, "gradient steps between validations")
    select_metric: Literal["auto", "loss_bc", "action_mse"] = option(
        "auto", "auto: action_mse for continuous actions, loss_bc for discrete"
    )


@dataclass
class PolicyConfig:
    """The policy network."""

    hidden_sizes: list[int] = option([256, 256], "MLP widths")
    normalize_obs: bool = option(True, "frozen statistics from the training demos, shared by env and demos")


@dataclass
class Config:
    env: EnvConfig = group(EnvConfig, id="HalfCheetah-v5")
    data: DataConfig = group(DataConfig, num_demos=25)
    policy: PolicyConfig = field(default_factory=PolicyConfig)
    optim: OptimConfig = field(default_factory=OptimConfig)
    eval: EvalConfig = group(EvalConfig, interval=2500)
    run: RunConfig = group(RunConfig, checkpoint_interval=2500)


if __name__ == "__main__":  # --help and bad overrides are answered before the heavy imports below
    from torchrl_irl.cli import preflight

    preflight(Config, prog="python recipes/bc/train.py")

import logging

import torch

from torchrl_irl.config import load
from torchrl_irl.data import load_demo_source, select_episodes, subsample, validate_demos
from torchrl_irl.data.validate import time_limit
from torchrl_irl.devices import resolve_device, to_device
from torchrl_irl.envs import NORM_KEY, ObsNormStats, make_env
from torchrl_irl.eval import RAW_RETURN_NOTE, BatchedEvaluator, score_from_metadata
from torchrl_irl.expert_quality import expert_caveat
from torchrl_irl.networks import make_actor
from torchrl_irl.objectives import BehaviorCloningLoss
from torchrl_irl.trainers import GeneratorState, RunContext, run_cli, seed_everything, write_summary
from torchrl_irl.trainers.base import TrainerHooks
from torchrl_irl.trainers.bc import BCTrainer, split_episodes

logger = logging.getLogger("recipes.bc")


def main(argv: list[str] | None = None) -> dict:
    # -- config and run directory --------------------------------------------------------------------------------
    cfg = load(Config, argv or [])
    device = resolve_device(cfg.run.device)  # the learner's; the evaluation envs step on the CPU
    torch.set_num_threads(cfg.run.num_threads)
    seed_everything(cfg.env.seed)
    run = RunContext(cfg, "bc")

    # -- demonstrations: first N episodes, split by episode, validated against the env ---------------------------
    all_demos, meta = load_demo_source(cfg.env.id, demo_path=cfg.data.demo_path, root=cfg.data.demo_root)
    demos = select_episodes(all_demos, cfg.data.num_demos)
    gen = torch.Generator().manual_seed(cfg.env.seed)
    train, val = split_episodes(demos, cfg.optim.val_fraction, generator=gen)
    train = subsample(train, cfg.data.subsample_every, generator=gen)
    probe_env = make_env(cfg.env.id)
    check = {"env": probe_env, "max_episode_steps": time_limit(cfg.env.id)}
    train = validate_demos(train, source=f"{cfg.env.id} demos", batch_size=cfg.optim.batch_size, batch_key="batch_size", **check)
    if val is not None:  # every split is checked, not only the one trained on
        val = validate_demos(val, source=f"{cfg.env.id} validation demos", **check)

    # -- one frozen normaliser for demos and env: the policy reads `observation_norm` in both --------------------
    obs_norm = ObsNormStats.from_observations(train["observation"]) if cfg.policy.normalize_obs else None
    in_key = NORM_KEY if obs_norm is not None else "observation"
    if obs_norm is not None:
        obs_norm.apply(train)
        if val is not None:
            obs_norm.apply(val)
    train, val = to_device(train, device), to_device(val, device)  # once, validated and normalised on the CPU

    # -- networks, loss, optimiser -----------------------------------------------------------------------------
    obs_dim = probe_env.observation_spec["observation"].shape[-1]
    hidden = tuple(cfg.policy.hidden_sizes)
    actor = to_device(make_actor(probe_env.action_spec, obs_dim, hidden_sizes=hidden, in_key=in_key), device)
    best_actor = to_device(make_actor(probe_env.action_spec, obs_dim, hidden_sizes=hidden, in_key=in_key), device)
    o = cfg.optim
    loss = to_device(
        BehaviorCloningLoss(actor, loss_type=o.loss_type, entropy_coeff=o.entropy_coeff, l2_coeff=o.l2_coeff), device
    )
    optim = torch.optim.Adam(loss.parameters(), lr=o.lr)

    # -- evaluation, checkpoints, the trainer ------------------------------------------------------------------
    evaluator = BatchedEvaluator(cfg.env.id, obs_norm=obs_norm)  # all episodes in lock-step

    def evaluate() -> dict[str, float]:
        res = evaluator(actor, num_episodes=cfg.eval.episodes, seed=cfg.env.seed + 1000)
        return {"eval/return": res.mean_return, "eval/normalized_score": score_from_metadata(res.mean_return, meta)}

    trainer = BCTrainer(
        loss,
        train,
        val,
        optim,
        num_steps=o.num_steps,
        batch_size=o.batch_size,
        best_actor=best_actor,
        val_interval=o.val_interval,
        select_metric=o.select_metric,
        generator=gen,
        hooks=TrainerHooks(evaluate=evaluate, eval_interval=cfg.eval.interval, log=run.log, progress=cfg.run.progress),
    )
    parts = {"loss": loss, "best_actor": best_actor, "optim": optim, "state": trainer, "sampler": GeneratorState(gen)}
    ckpt = run.checkpointer(cfg.run.checkpoint_interval, **parts, **({"obs_norm": obs_norm} if obs_norm else {}))
    trainer.hooks.checkpoint = ckpt.save
    result = trainer.train()
    ckpt.save(result.steps, force=True)

    # -- the selected policy on the env's true reward; summary.json ----------------------------------------------
    res = evaluator(best_actor, num_episodes=cfg.eval.final_episodes, seed=cfg.env.seed + 2000)
    evaluator.close()
    score = score_from_metadata(res.mean_return, meta)
    run.log({"final/return": res.mean_return, "final/normalized_score": score}, result.steps)
    summary = {
        "algo": "bc",
        "env": cfg.env.id,
        "seed": cfg.env.seed,
        "num_demos": cfg.data.num_demos,
        "demo_transitions": int(train.shape[0]),
        "steps": result.steps,
        "best_step": result.extras["best_step"],
        "select_metric": o.select_metric,
        "best_val_loss": result.extras["best_val_loss"] if val is not None else None,
        "final_return_mean": res.mean_return,
        "final_return_std": res.std_return,
        "normalized_score": score,
        "expert_note": expert_caveat(meta),  # an expert that had not converged, or unknown
        "expert_return_mean": meta["expert_return_mean"] if meta is not None else None,
        "random_return_mean": meta["random_return_mean"] if meta is not None else None,
        "env_steps": 0,  # BC never interacts with the env while learning
        "wall_time_s": run.elapsed(),
        "demo_path": cfg.data.demo_path,
    }
    if score is None:
        summary["score_note"] = RAW_RETURN_NOTE
    write_summary(run.run_dir, summary)
    run.close()
    shown = "n/a (raw return)" if score is None else f"{score:.3f}"
    logger.info("BC %s: return %.1f ± %.1f, normalised score %s", cfg.env.id, res.mean_return, res.std_return, shown)
    return summary


if __name__ == "__main__":
    run_cli(main)
