"""Conditional imitation: BC of a command-conditioned policy on the point-mass navigation task.

    python recipes/conditional/train.py policy=branched num_demos=60

Codevilla et al. (2018), "End-to-end Driving via Conditional Imitation Learning", arXiv:1710.02410: the
observation (position, velocity) does not say which goal to reach; the command does. The branched policy has
one head per command, selected by the command; ``policy=unconditioned`` (observation only) shows what is lost
without it, ``policy=command_input`` is the paper's concatenation baseline.

Reads top to bottom: config → scripted-expert demos with balanced commands (validated, split by episode) →
policy → BC loss → training with best-on-validation selection → success rate per command → summary.json.
"""

from __future__ import annotations

if __name__ == "__main__":  # --help and bad overrides are answered before the heavy imports below
    from torchrl_irl.cli import preflight

    preflight(__file__)

import logging
from pathlib import Path

import torch

from torchrl_irl.conditional import (
    COMMAND_KEY,
    POINT_MASS_ENV_ID,
    PointMassNavEnv,
    collect_command_demos,
    make_conditional_actor,
    make_scripted_expert,
    success_rate_per_command,
)
from torchrl_irl.data import validate_demos
from torchrl_irl.devices import resolve_device, to_device
from torchrl_irl.objectives import BehaviorCloningLoss
from torchrl_irl.trainers import GeneratorState, RunContext, load_config, run_cli, seed_everything, write_summary
from torchrl_irl.trainers.bc import BCState, split_episodes, train_bc

logger = logging.getLogger("recipes.conditional")


def main(argv: list[str] | None = None) -> dict:
    cfg = load_config(Path(__file__).with_name("config.yaml"), argv)
    if cfg.env != POINT_MASS_ENV_ID:
        raise ValueError(f"env: this recipe runs the command-conditioned task {POINT_MASS_ENV_ID!r}, got {cfg.env!r}.")
    device = resolve_device(cfg.device)  # the learner's; the point-mass envs step on the CPU
    torch.set_num_threads(cfg.num_threads)
    seed_everything(cfg.seed)
    run = RunContext(cfg, f"conditional_{cfg.policy}")
    env_kwargs = {"horizon": cfg.horizon, "goal_radius": cfg.goal_radius, "noise_std": cfg.noise_std}

    # -- demonstrations labelled with a command, split by episode ------------------------------------------
    demos = collect_command_demos(make_scripted_expert(), cfg.num_demos, seed=cfg.seed + 10_000, env_kwargs=env_kwargs)
    probe_env = PointMassNavEnv(**env_kwargs)
    demos = validate_demos(demos, env=probe_env, source="point-mass demos", batch_size=None)
    gen = torch.Generator().manual_seed(cfg.seed)
    train, val = split_episodes(demos, cfg.val_fraction, generator=gen)
    counts = torch.bincount(train[COMMAND_KEY], minlength=probe_env.num_commands).tolist()
    logger.info("demos: %d transitions (%d for training; per command %s)", demos.shape[0], train.shape[0], counts)

    # -- policy and loss -------------------------------------------------------------------------------------
    def make_policy():
        return make_conditional_actor(
            cfg.policy,
            probe_env.action_spec,
            probe_env.observation_spec["observation"].shape[-1],
            probe_env.num_commands,
            hidden_sizes=tuple(cfg.hidden_sizes),
            head_sizes=tuple(cfg.head_sizes),
        )

    actor, best_actor = to_device(make_policy(), device), to_device(make_policy(), device)
    loss = BehaviorCloningLoss(actor, loss_type=cfg.loss_type, entropy_coeff=cfg.entropy_coeff, l2_coeff=cfg.l2_coeff)
    loss = to_device(loss, device)
    optim = torch.optim.Adam(loss.parameters(), lr=cfg.lr)
    state = BCState()
    ckpt = run.checkpointer(
        cfg.checkpoint_interval, loss=loss, best_actor=best_actor, optim=optim, state=state, sampler=GeneratorState(gen)
    )

    def success(policy, episodes: int, seed: int) -> dict[str, float]:
        return success_rate_per_command(policy, num_episodes_per_command=episodes, seed=seed, env_kwargs=env_kwargs)

    def on_validation(step: int, metrics: dict) -> None:
        if step % cfg.eval_interval == 0:
            rates = success(actor, cfg.eval_episodes, cfg.seed + 1000)
            metrics.update({f"eval/success_{name}": rate for name, rate in rates.items()})
            metrics["eval/success_mean"] = sum(rates.values()) / len(rates)
        run.log(metrics, step)
        ckpt.save(step)

    train_bc(
        loss,
        to_device(train, device),  # once, after the split on the CPU
        to_device(val, device),
        optim,
        num_steps=cfg.num_steps,
        batch_size=min(cfg.batch_size, train.shape[0]),
        state=state,
        best_actor=best_actor,
        val_interval=cfg.val_interval,
        select_metric=cfg.select_metric,
        callback=on_validation,
        generator=gen,
    )
    ckpt.save(state.step, force=True)

    # -- success rate per command, on start states never used for selection ------------------------------------
    rates = success(best_actor, cfg.final_eval_episodes, cfg.seed + 3000)
    mean = sum(rates.values()) / len(rates)
    run.log({**{f"final/success_{k}": v for k, v in rates.items()}, "final/success_mean": mean}, state.step)
    summary = {
        "algo": "conditional_bc",
        "env": cfg.env,
        "policy": cfg.policy,
        "seed": cfg.seed,
        "num_demos": cfg.num_demos,
        "demo_transitions": int(train.shape[0]),
        "steps": state.step,
        "best_step": state.best_step,
        "select_metric": cfg.select_metric,
        "best_val_loss": state.best_val_loss if val is not None else None,
        "success_per_command": rates,
        "success_mean": mean,
        "final_eval_episodes_per_command": cfg.final_eval_episodes,
        "env_steps": 0,
        "wall_time_s": run.elapsed(),
    }
    write_summary(run.run_dir, summary)
    run.close()
    logger.info("conditional BC (%s): success per command %s", cfg.policy, {k: round(v, 2) for k, v in rates.items()})
    return summary


if __name__ == "__main__":
    run_cli(main)
