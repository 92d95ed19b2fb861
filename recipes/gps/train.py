"""Guided Policy Search (deck ``000_…``; Levine & Koltun 2013, Levine & Abbeel 2014) by dual gradient descent.

    python recipes/gps/train.py                               # Pendulum-v1 swing-up, analytic model, ~1 min
    python recipes/gps/train.py env=InvertedPendulum-v5       # MuJoCo finite-difference derivatives
    python recipes/gps/train.py env=InvertedPendulum-v5 dynamics=lg

Reads top to bottom: config → control task (dynamics, cost, observation map) → initial conditions → policy →
GPSPolicyLoss → checkpointer (restores in place on resume=true) → the loop (:class:`GuidedPolicySearch`: iLQR
on the augmented Lagrangian → supervised policy step → dual step, diagnostics to TensorBoard every iteration) →
evaluation on the env's true reward from held-out initial states: the policy alone, the iLQR controller, a
uniform random policy → summary.json.
"""

from __future__ import annotations

if __name__ == "__main__":  # --help and bad overrides are answered before the heavy imports below
    from torchrl_irl.cli import preflight

    preflight(__file__)

import logging
from pathlib import Path

import torch
from tensordict.nn import TensorDictModule
from torch import nn
from tqdm import tqdm

from torchrl_irl.control.tasks import make_task
from torchrl_irl.devices import resolve_device, to_device
from torchrl_irl.objectives.gps import GPSPolicyLoss
from torchrl_irl.trainers import RunContext, load_config, run_cli, seed_everything, write_summary
from torchrl_irl.trainers.gps import (
    GuidedPolicySearch,
    ObservationStandardizer,
    evaluate_ilqr,
    evaluate_policy,
    evaluate_random,
)

logger = logging.getLogger("recipes.gps")


def fraction_of(ret: float, reference: float, random: float) -> float:
    """``(ret − random) / (reference − random)``: 1 at the reference's return, 0 at a random policy's (returns
    may be negative, so a plain ratio would mislead)."""
    return float((ret - random) / (reference - random))


def main(argv: list[str] | None = None) -> dict:
    # -- config -------------------------------------------------------------------------------------------------
    argv = list(argv or [])
    cfg = load_config(Path(__file__).with_name("config.yaml"), argv)
    device = resolve_device(cfg.device)  # the policy's device; iLQR and the simulator stay on the CPU
    torch.set_num_threads(cfg.num_threads)
    seed_everything(cfg.seed)
    run = RunContext(cfg, "gps")

    # -- task and initial conditions (one optimised trajectory each) ---------------------------------------------
    task = make_task(cfg.env, horizon=cfg.horizon, initial_guess=cfg.initial_guess)
    train_seeds = [cfg.seed * 1000 + i for i in range(cfg.num_conditions)]
    eval_seeds = [10_000 + cfg.seed * 100 + i for i in range(cfg.eval_episodes)]
    x0 = task.initial_states(train_seeds)

    # -- policy and its loss ------------------------------------------------------------------------------------
    obs_dim = task.observation(x0[:1]).shape[-1]
    # first layer: observation statistics frozen from the first θ-step's pairs (ObservationStandardizer)
    layers, width = ([ObservationStandardizer(obs_dim)] if cfg.normalize_observations else []), obs_dim
    for h in cfg.hidden_sizes:
        layers += [nn.Linear(width, h), nn.Tanh()]
        width = h
    actor = TensorDictModule(nn.Sequential(*layers, nn.Linear(width, task.action_dim)), ["observation"], ["action"])
    loss = to_device(GPSPolicyLoss(actor, rho=cfg.rho_init), device)
    optim = torch.optim.Adam(loss.parameters(), lr=cfg.lr)
    gps = GuidedPolicySearch(
        task,
        loss,
        optim,
        x0,
        rho_init=cfg.rho_init,
        rho_growth=cfg.rho_growth,
        rho_max=cfg.rho_max,
        dual_lr=cfg.dual_lr,
        policy_epochs=cfg.policy_epochs,
        minibatch_size=cfg.minibatch_size,
        ilqr_iterations=cfg.ilqr_iterations,
        first_ilqr_iterations=cfg.first_ilqr_iterations,
        dynamics=cfg.dynamics,
        lg_samples=cfg.lg_samples,
        lg_noise=cfg.lg_noise,
        augment_samples=cfg.augment_samples,
        augment_noise=cfg.augment_noise,
        lg_tracking=cfg.lg_tracking,
        coupling=cfg.coupling,
        generator=torch.Generator().manual_seed(cfg.seed),
    )
    ckpt = run.checkpointer(cfg.checkpoint_interval, loss=loss, optim=optim, gps=gps)

    # -- the loop: τ-step (iLQR) → θ-step (GPSPolicyLoss) → λ-step; diagnostics every iteration ------------------
    history = gps.history  # restored on resume
    bar = tqdm(total=cfg.iterations, initial=gps.iteration, disable=not cfg.progress, desc="gps")
    while gps.iteration < cfg.iterations:
        if cfg.total_frames is not None and gps.env_samples >= cfg.total_frames:
            logger.info("total_frames=%d reached after %d env samples: stopping.", cfg.total_frames, gps.env_samples)
            break
        diagnostics = gps.step()
        if cfg.eval_interval and gps.iteration % cfg.eval_interval == 0:  # the learning curve: the policy alone
            diagnostics["eval_return"] = float(evaluate_policy(task, actor, eval_seeds).mean())
        history.append(diagnostics)
        run.log({f"train/{k}": v for k, v in diagnostics.items()}, gps.iteration)
        ckpt.save(gps.iteration)
        bar.update(1)
        bar.set_postfix(cost=f"{diagnostics['cost']:.1f}", viol=f"{diagnostics['constraint_violation_mean']:.3g}")
    bar.close()
    ckpt.save(gps.iteration, force=True)

    # -- evaluation on the env's true reward from held-out initial states ---------------------------------------
    policy_returns = evaluate_policy(task, actor, eval_seeds)
    ilqr_returns, _ = evaluate_ilqr(task, eval_seeds, max_iterations=cfg.eval_ilqr_iterations)
    random_returns = evaluate_random(task, eval_seeds, seed=cfg.seed)
    fraction = fraction_of(policy_returns.mean(), ilqr_returns.mean(), random_returns.mean())
    run.log(
        {
            "final/return": policy_returns.mean(),
            "final/ilqr_return": ilqr_returns.mean(),
            "final/fraction_of_ilqr": fraction,
        },
        gps.iteration,
    )
    summary = {
        "algo": "gps",
        "env": cfg.env,
        "seed": cfg.seed,
        "dynamics": cfg.dynamics,
        "coupling": cfg.coupling,
        "iterations": gps.iteration,
        "num_conditions": cfg.num_conditions,
        "horizon": task.horizon,
        "final_return_mean": float(policy_returns.mean()),
        "final_return_std": float(policy_returns.std()),
        "ilqr_return_mean": float(ilqr_returns.mean()),
        "ilqr_return_std": float(ilqr_returns.std()),
        "random_return_mean": float(random_returns.mean()),
        "fraction_of_ilqr": fraction,
        "policy_returns": policy_returns.tolist(),
        "ilqr_returns": ilqr_returns.tolist(),
        "env_steps": int(gps.env_samples),  # samples of the simulator as a black box (dynamics=lg)
        "model_steps": int(gps.model_steps),  # iLQR line-search steps through the model (dynamics=model)
        "history": history,
        "wall_time_s": run.elapsed(),
        "command": "python recipes/gps/train.py " + " ".join(argv),
    }
    write_summary(run.run_dir, summary)
    run.close()
    logger.info(
        "GPS %s: policy %.1f ± %.1f, iLQR %.1f, random %.1f: fraction of iLQR %.3f",
        cfg.env,
        policy_returns.mean(),
        policy_returns.std(),
        ilqr_returns.mean(),
        random_returns.mean(),
        fraction,
    )
    return summary


if __name__ == "__main__":
    run_cli(main)
