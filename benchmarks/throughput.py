"""Throughput of one adversarial iteration, stage by stage, at imitation's GAIL hyper-parameters.

    python benchmarks/throughput.py                                   # HalfCheetah-v5, lean vs TorchRL baseline
    python benchmarks/throughput.py --env Pendulum-v1 --iterations 5 --modes lean

One iteration = collect 2048 frames → discriminator updates → relabel the batch (LearnedReward) → GAE → PPO
(10 epochs, minibatch 64, 64×64 tanh networks, ClipPPOLoss objective). Modes (``--modes``; see ``MODES``):

* ``torchrl``: TorchRL's ``Collector`` over a ``SerialEnv`` of ``make_env`` envs and ``ClipPPOLoss`` called on
  TensorDict minibatches (the TorchRL PPO-recipe shape);
* ``lean``: :class:`~torchrl_irl.trainers.adversarial.GymVectorCollector` and the tensor path of
  :class:`~torchrl_irl.trainers.adversarial.PPOUpdate` -- the same data and the same objective
  (tests/trainers/test_adversarial.py checks both), without per-step and per-minibatch TensorDicts;
* ``gymenv``, ``multisync-N``, ``async-1``, ``ray-N``: the PPO fast path with another collector -- TorchRL's own
  ``GymEnv(env, num_envs=8)``, ``MultiSyncCollector`` with N worker processes, ``MultiAsyncCollector`` with one
  worker collecting while the driver updates (off-policy by one update), ``RayCollector`` with N actors.

CPU seconds are the driver process's: with worker processes (every mode but ``torchrl`` and ``lean``) they leave
out the workers' stepping, so compare those modes on wall time.

Prints, per mode, wall and CPU (process) seconds per iteration for each stage and env steps/s, plus raw
gymnasium stepping measured in the same process as a yardstick of how busy the machine is. Writes
``benchmarks/results/throughput.md``. Demos: the shipped expert's if there is one, else random transitions of
the right shapes (throughput does not depend on what is imitated).
"""

from __future__ import annotations

import argparse
import json
import logging
import multiprocessing
import os
import statistics
import sys
import time
from concurrent.futures import ProcessPoolExecutor

import torch
from _common import policy_update, raw_gym_steps_per_s, stamp, write_result
from tensordict import TensorDict
from tensordict.nn import InteractionType
from torchrl.collectors import Collector
from torchrl.envs import Compose, DoubleToFloat, GymEnv, RewardSum, StepCounter, TransformedEnv
from torchrl.objectives.value import GAE

from torchrl_irl.data import available_experts, load_expert_demos, select_episodes
from torchrl_irl.envs import NORM_KEY, ObsNormStats, make_env
from torchrl_irl.networks import make_actor, make_value
from torchrl_irl.objectives.gail import GAILDiscriminatorLoss
from torchrl_irl.rewards.networks import make_discriminator
from torchrl_irl.rewards.transform import LearnedReward
from torchrl_irl.trainers.adversarial import STAGES, AdversarialTrainer
from torchrl_irl.trainers.base import TrainerHooks
from torchrl_irl.trainers.builders import build_collector
from torchrl_irl.trainers.updates import DiscriminatorUpdate

logger = logging.getLogger("benchmarks.throughput")

# imitation's GAIL benchmark shape (SB3 PPO): 2048 frames per batch, 10 epochs, minibatch 64, 64x64 networks.
HPARAMS = {
    "frames_per_batch": 2048,
    "num_envs": 8,
    "ppo_epochs": 10,
    "minibatch_size": 64,
    "hidden_sizes": (64, 64),
    "lr": 3e-4,
    "clip_epsilon": 0.2,
    "critic_coeff": 0.5,
    "loss_critic_type": "l2",
    "normalize_advantage": True,
    "max_grad_norm": 0.5,
    "num_discriminator_updates": 2,
    "discriminator_batch_size": 1024,
}


# torchrl: TorchRL Collector over SerialEnv + ClipPPOLoss on TensorDict minibatches (the TorchRL PPO-recipe shape);
# every other mode runs the PPO fast path, so only the collection differs from lean. gymenv: TorchRL's
# GymEnv(num_envs=8); multisync-N / ray-N: N worker processes / Ray actors; async-1: one worker process collecting
# during the update (batches one update stale). ray-2 needs RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER=0 (loopback only).
MODES = ("torchrl", "lean", "gymenv", "multisync-1", "multisync-2", "async-1", "ray-2")


class _Cfg(dict):
    __getattr__ = dict.__getitem__


def _demos(env_id: str, env, obs_norm_from: int = 4):
    if env_id in available_experts():
        return select_episodes(load_expert_demos(env_id), obs_norm_from)
    n = 4000
    obs_dim = env.observation_spec["observation"].shape[-1]
    spec = env.action_spec_unbatched
    low, high = spec.space.low, spec.space.high
    g = torch.Generator().manual_seed(0)
    return TensorDict(
        {
            "observation": torch.randn(n, obs_dim, generator=g),
            "action": low + (high - low) * torch.rand(n, *spec.shape, generator=g),
            "next": {
                "observation": torch.randn(n, obs_dim, generator=g),
                "terminated": torch.zeros(n, 1, dtype=torch.bool),
            },
        },
        [n],
    )


def gymenv_collector(env_id: str, actor, obs_norm: ObsNormStats, num_envs: int, frames: int, total: int, seed: int):
    """TorchRL's own gymnasium vector env (``GymEnv(env_id, num_envs=N)``, gymnasium's AsyncVectorEnv: one
    subprocess per env) with make_env's transforms, under TorchRL's ``Collector``."""
    env = TransformedEnv(
        GymEnv(env_id, num_envs=num_envs), Compose(DoubleToFloat(), StepCounter(), RewardSum(), obs_norm.transform())
    )
    env.set_seed(seed)
    return Collector(
        env,
        actor,
        frames_per_batch=frames,
        total_frames=total,
        exploration_type=InteractionType.RANDOM,
        auto_register_policy_transforms=False,
    )


# GAIL-TRPO (--optimizer trpo): the GAIL recipe's TRPO defaults, with the HalfCheetah max_kl of benchmarks/adversarial.py
TRPO_HPARAMS = {
    "max_kl": 0.01,
    "damping": 0.1,
    "cg_iters": 10,
    "backtrack_iters": 10,
    "backtrack_coeff": 0.8,
    "critic_lr": 1e-3,
    "critic_epochs": 5,
    "critic_minibatch_size": 64,
}


def run_mode(
    mode: str, env_id: str, iterations: int, seed: int = 0, compile: bool = False, optimizer: str = "ppo"
) -> dict:
    """Time ``iterations`` adversarial iterations (after one warm-up iteration) in ``mode``.

    Returns the median over iterations of each stage's wall and CPU seconds (a shared machine makes single
    iterations noisy).
    """
    torch.manual_seed(seed)
    cfg = _Cfg(HPARAMS, **TRPO_HPARAMS, ppo_fast_path=mode != "torchrl", ppo_compile=compile)
    probe = make_env(env_id)
    demos = _demos(env_id, probe)
    obs_norm = ObsNormStats.from_observations(demos["observation"])
    obs_norm.apply(demos)
    obs_dim = probe.observation_spec["observation"].shape[-1]
    spec = probe.action_spec_unbatched
    actor = make_actor(
        spec, obs_dim, hidden_sizes=cfg.hidden_sizes, activation="tanh", in_key=NORM_KEY, state_dependent_scale=False
    )
    critic = make_value(obs_dim, hidden_sizes=cfg.hidden_sizes, in_key=NORM_KEY)
    disc = make_discriminator(obs_dim, spec.shape[-1], observation_key=NORM_KEY)
    disc_loss = GAILDiscriminatorLoss(
        disc,
        expert_batch_size=cfg.discriminator_batch_size,
        agent_batch_size=cfg.discriminator_batch_size,
        generator=torch.Generator().manual_seed(seed + 1),
    )
    update, _ = policy_update(optimizer, actor, critic, cfg, generator=torch.Generator().manual_seed(seed + 2))
    total = (iterations + 1) * cfg.frames_per_batch
    kind, _, workers = mode.partition("-")
    if kind == "gymenv":
        collector = gymenv_collector(env_id, actor, obs_norm, cfg.num_envs, cfg.frames_per_batch, total, seed)
    else:
        collector = build_collector(
            kind,
            env_id,
            actor,
            obs_norm=obs_norm,
            num_envs=cfg.num_envs,
            frames_per_batch=cfg.frames_per_batch,
            total_frames=total,
            seed=seed,
            num_workers=int(workers or 1),
        )
    trainer = AdversarialTrainer(
        collector,
        reward_update=DiscriminatorUpdate(
            disc_loss,
            torch.optim.Adam(disc.parameters(), lr=3e-4),
            expert=demos,
            num_updates=cfg.num_discriminator_updates,
        ),
        reward_transform=LearnedReward(disc, form="gail", normalize="standard"),
        value_estimator=GAE(gamma=0.99, lmbda=0.95, value_network=critic, average_gae=False),
        policy_update=update,
        allow_variable_horizon=True,
        hooks=TrainerHooks(progress=False),
    )

    per_iteration: list[tuple[dict, dict]] = []
    stages = [s for s in STAGES[:5]]

    def record(batch, metrics):
        if trainer.state.batches > 1:  # the first iteration is the warm-up (and the compilation, if any)
            t = trainer.timer
            per_iteration.append(({s: t.last[s] for s in stages}, {s: t.last_cpu[s] for s in stages}))

    trainer.on_batch = record
    t0 = time.perf_counter()
    trainer.train()
    collector.shutdown()
    warmup = trainer.timer.totals["policy"] - sum(w["policy"] for w, _ in per_iteration)
    wall = {s: statistics.median(w[s] for w, _ in per_iteration) for s in stages}
    cpu = {s: statistics.median(c[s] for _, c in per_iteration) for s in stages}
    frames = cfg.frames_per_batch
    logger.info("%s: %.1f s in all, first policy update %.1f s", mode, time.perf_counter() - t0, warmup)
    return {
        "mode": mode + ("+compile" if compile else ""),
        "first_policy_update_s": warmup,
        "wall": wall,
        "cpu": cpu,
        "steps_per_s": frames / sum(wall.values()),
        "steps_per_cpu_s": frames / sum(cpu.values()),
        "ppo_fast_path": getattr(update, "fast", None),
    }


def format_results(
    env_id: str,
    results: list[dict],
    raw: tuple[float, float],
    iterations: int,
    repeats: int,
    modes: list[str],
    optimizer: str = "ppo",
) -> str:
    stages = [s for s in STAGES if s in results[0]["wall"]]
    head = "| stage | " + " | ".join(f"{r['mode']} wall s | {r['mode']} CPU s" for r in results) + " |"
    lines = [head, "|---|" + "---|---|" * len(results)]
    for s in stages:
        lines.append(f"| {s} | " + " | ".join(f"{r['wall'][s]:.3f} | {r['cpu'][s]:.3f}" for r in results) + " |")
    lines.append(
        "| **env steps/s** | "
        + " | ".join(f"**{r['steps_per_s']:.0f}** | **{r['steps_per_cpu_s']:.0f}** (per CPU-s)" for r in results)
        + " |"
    )
    lines.append(
        "| first policy update (warm-up, compilation) s | "
        + " | ".join(f"{r['first_policy_update_s']:.1f} | " for r in results)
        + " |"
    )
    return (
        f"### Adversarial iteration throughput, {env_id} (GAIL, {optimizer.upper()})\n\n"
        + (
            "2048 frames per batch (8 envs × 256 steps), 10 PPO epochs, minibatch 64, 64×64 tanh networks, "
            if optimizer == "ppo"
            else f"2048 frames per batch (8 envs × 256 steps), one TRPO step (max_kl {TRPO_HPARAMS['max_kl']}, "
            f"{TRPO_HPARAMS['cg_iters']} CG iterations) + {TRPO_HPARAMS['critic_epochs']} value epochs of minibatch "
            f"{TRPO_HPARAMS['critic_minibatch_size']}, 64×64 tanh networks, "
        )
        + f"{HPARAMS['num_discriminator_updates']} discriminator updates of {HPARAMS['discriminator_batch_size']} "
        f"per side. Seconds per iteration: median of {iterations} iterations after one warm-up, best of {repeats} "
        "interleaved repeats (a shared machine only ever adds time).\n\n"
        + "\n".join(lines)
        + (
            f"\n\nlean / raw gymnasium stepping (wall): {lean_ratio:.2f}×."
            if (lean_ratio := next((r["steps_per_s"] / raw[0] for r in results if r["mode"] == "lean"), None))
            else ""
        )
        + f"\n\nRaw gymnasium {env_id} stepping in the same process (random actions, best repeat): {raw[0]:.0f} steps/s wall, "
        f"{raw[1]:.0f} per CPU-s. {stamp()}.\n"
        "CPU s are the driver process's only: modes with worker processes (gymenv, multisync, async, ray) leave "
        "the workers' stepping out of them, so compare those on wall time.\n"
        f"Command: `python benchmarks/throughput.py --env {env_id} --iterations {iterations} --repeats {repeats} "
        f"--modes {' '.join(modes)}"
        + (f" --optimizer {optimizer}" if optimizer != "ppo" else "")
        + (" --compile" if any("compile" in r["mode"] for r in results) else "")
        + "`\n"
    )


def best_of(runs: list[dict]) -> dict:
    """Per stage, the least-disturbed of several repeats (min of the per-repeat medians): on a shared machine the
    other processes only ever add time."""
    out = dict(runs[0])
    for key in ("wall", "cpu"):
        out[key] = {s: min(r[key][s] for r in runs) for s in runs[0][key]}
    out["steps_per_s"] = HPARAMS["frames_per_batch"] / sum(out["wall"].values())
    out["steps_per_cpu_s"] = HPARAMS["frames_per_batch"] / sum(out["cpu"].values())
    out["first_policy_update_s"] = min(r["first_policy_update_s"] for r in runs)
    return out


def main() -> None:
    p = argparse.ArgumentParser()
    p.add_argument("--env", default="HalfCheetah-v5")
    p.add_argument("--iterations", type=int, default=4)
    p.add_argument("--repeats", type=int, default=3, help="interleaved repeats of every mode; the best is reported")
    p.add_argument("--modes", nargs="+", default=["torchrl", "lean"], choices=MODES)
    p.add_argument("--compile", action="store_true", help="also time lean with torch.compile'd PPO minibatches")
    p.add_argument("--threads", type=int, default=1)
    p.add_argument(
        "--optimizer", default="ppo", choices=["ppo", "trpo"], help="the policy step (GAIL-PPO or GAIL-TRPO)"
    )
    args = p.parse_args()
    torch.set_num_threads(args.threads)
    variants = [(mode, False) for mode in args.modes] + ([("lean", True)] if args.compile else [])
    runs: dict[tuple, list[dict]] = {v: [] for v in variants}
    raws = []
    # Every (repeat, mode) runs in a fresh process: no state (allocator, caches, warm-ups) leaks between modes.
    ctx = multiprocessing.get_context("spawn")
    with ProcessPoolExecutor(
        max_workers=1,
        mp_context=ctx,
        max_tasks_per_child=1,
        initializer=torch.set_num_threads,
        initargs=(args.threads,),
    ) as pool:
        for _ in range(args.repeats):
            raws.append(pool.submit(raw_gym_steps_per_s, args.env).result())
            for mode, compile in variants:
                job = pool.submit(run_mode, mode, args.env, args.iterations, compile=compile, optimizer=args.optimizer)
                runs[(mode, compile)].append(job.result())
    results = [best_of(runs[v]) for v in variants]
    raw = (max(r[0] for r in raws), max(r[1] for r in raws))
    text = format_results(args.env, results, raw, args.iterations, args.repeats, args.modes, args.optimizer)
    print(text)  # noqa: T201 - benchmarks report on stdout
    name = f"throughput_{args.env}" if args.env != "HalfCheetah-v5" else "throughput"
    name += "_trpo" if args.optimizer == "trpo" else ""
    write_result(name + ".md", text)
    raw_record = {  # every repeat of every mode, not only the best one the table shows
        "command": "python benchmarks/throughput.py " + " ".join(sys.argv[1:]),
        "stamp": stamp(),
        "load_average_at_end": list(os.getloadavg()),
        "raw_gym_steps_per_s": raws,
        "runs": {f"{mode}{'+compile' if compile else ''}": runs[(mode, compile)] for mode, compile in variants},
    }
    write_result(name + "_raw.json", json.dumps(raw_record, indent=1, default=float) + "\n")


if __name__ == "__main__":
    logging.basicConfig(level=logging.WARNING)
    main()
