"""Where one GAIL iteration's time goes, stage by stage, at benchmarks/throughput.py's hyper-parameters.

    python benchmarks/profile_iteration.py --iterations 3

In one process (HalfCheetah-v5, 8 envs × 256 steps, 64×64 tanh networks) it times, in CPU seconds per
2048-frame iteration (median over ``--iterations`` after one warm-up):

* collection with the lean ``GymVectorCollector``: gymnasium ``env.step`` (MuJoCo and its wrappers), the policy's
  per-step forward and sample (``TensorActor.sample``), and the rest (bookkeeping in numpy, the batch log-prob and
  the TED TensorDict);
* the PPO update (10 epochs × 32 minibatches of 64) three ways on the same batch from the same weights:
  ``ClipPPOLoss`` on TensorDict minibatches, the tensor fast path on autograd, and the written-out gradients
  (the default), the last two split per minibatch step into forward (+ backward where written out), gradient
  clipping, the Adam step, and the rest (backward on autograd, the loop);
* the TRPO update: the policy gradient, the conjugate gradient on Fisher-vector products, the line search, and the
  value fit (5 epochs × 32 minibatches).

Timing wrappers around the named calls, not a sampling profiler: what they add (two clock reads per call) is
below a microsecond. The reward is random (the discriminator is not what is profiled; throughput.py times it).
Writes ``benchmarks/results/profile_iteration.md`` and ``profile_iteration_raw.json`` (every iteration, the
commit, the machine and ``uptime``).
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import time
from collections import defaultdict
from collections.abc import Callable

import torch
from _common import policy_update, stamp, write_result
from throughput import HPARAMS, TRPO_HPARAMS, _Cfg
from torchrl.objectives.value import GAE

from torchrl_irl.envs import NORM_KEY, ObsNormStats, make_env
from torchrl_irl.networks import make_actor, make_value
from torchrl_irl.trainers.builders import build_collector
from torchrl_irl.trainers.updates import PPOUpdate

ENV = "HalfCheetah-v5"


class Clock:
    """CPU seconds spent inside wrapped callables, by name."""

    def __init__(self) -> None:
        self.cpu: dict[str, float] = defaultdict(float)
        self.calls: dict[str, int] = defaultdict(int)

    def wrap(self, name: str, fn: Callable, when: Callable[[], bool] | None = None) -> Callable:
        def timed(*args, **kwargs):
            if when is not None and not when():
                return fn(*args, **kwargs)
            c = time.process_time()
            try:
                return fn(*args, **kwargs)
            finally:
                self.cpu[name] += time.process_time() - c
                self.calls[name] += 1

        return timed

    def reset(self) -> None:
        self.cpu.clear()
        self.calls.clear()


def _setup(seed: int = 0):
    torch.manual_seed(seed)
    cfg = _Cfg(HPARAMS, **TRPO_HPARAMS, ppo_fast_path=True, ppo_compile=False)
    spec = make_env(ENV).action_spec_unbatched
    obs_dim = 17
    actor = make_actor(
        spec, obs_dim, hidden_sizes=cfg.hidden_sizes, activation="tanh", in_key=NORM_KEY, state_dependent_scale=False
    )
    critic = make_value(obs_dim, hidden_sizes=cfg.hidden_sizes, in_key=NORM_KEY)
    collector = build_collector(
        "lean",
        ENV,
        actor,
        obs_norm=ObsNormStats.from_observations(torch.randn(1000, obs_dim, generator=torch.Generator().manual_seed(0))),
        num_envs=cfg.num_envs,
        frames_per_batch=cfg.frames_per_batch,
        total_frames=-1,
        seed=seed,
    )
    gae = GAE(gamma=0.99, lmbda=0.95, value_network=critic, average_gae=False)
    return cfg, actor, critic, collector, gae


def profile_collection(collector, iterations: int) -> list[dict]:
    clock = Clock()
    for env in collector.envs:
        env.step = clock.wrap("env.step", env.step)
    collector.actor.sample = clock.wrap("policy forward + sample", collector.actor.sample)
    collector.next_batch()  # warm-up
    out = []
    for _ in range(iterations):
        clock.reset()
        c = time.process_time()
        collector.next_batch()
        total = time.process_time() - c
        row = dict(clock.cpu)
        row["rest: numpy bookkeeping, batch log-prob, TED TensorDict"] = total - sum(clock.cpu.values())
        row["total"] = total
        out.append(row)
    return out


def _batch(collector, gae):
    batch = collector.next_batch()
    batch["next", "reward"] = torch.randn_like(batch["next", "reward"])
    with torch.no_grad():
        gae(batch)
    return batch


def profile_ppo(cfg, actor, critic, batch, iterations: int) -> dict[str, list[dict]]:
    variants = {
        "ClipPPOLoss on TensorDict minibatches": {"fast": False},
        "tensor fast path, autograd": {"manual_backward": False},
        "written-out gradients (default)": {},
    }
    start = {k: v.clone() for k, v in {**actor.state_dict(), **critic.state_dict()}.items()}
    out = {}
    for name, kwargs in variants.items():
        actor.load_state_dict({k: start[k] for k in actor.state_dict()})
        critic.load_state_dict({k: start[k] for k in critic.state_dict()})
        update, _ = policy_update("ppo", actor, critic, cfg, generator=torch.Generator().manual_seed(2))
        update = PPOUpdate(
            update.loss,
            update.optimizer,
            num_epochs=cfg.ppo_epochs,
            minibatch_size=cfg.minibatch_size,
            max_grad_norm=cfg.max_grad_norm,
            generator=torch.Generator().manual_seed(2),
            **kwargs,
        )
        clock = Clock()
        update.optimizer.step = clock.wrap("Adam step", update.optimizer.step)
        update._clip_grad_norm = clock.wrap("gradient clip", update._clip_grad_norm)
        if update.manual:
            update._manual_minibatch = clock.wrap("forward + written-out backward", update._manual_minibatch)
            update._grads.clip_norm_ = clock.wrap("gradient clip", update._grads.clip_norm_)
            if update._adam is not None:
                update._adam.step = clock.wrap("Adam step", update._adam.step)
        elif update.fast:
            update._minibatch_loss = clock.wrap("forward", update._minibatch_loss)
        else:
            update.loss.forward = clock.wrap("forward", update.loss.forward)
        update(batch.clone())  # warm-up
        rows = []
        for _ in range(iterations):
            clock.reset()
            c = time.process_time()
            update(batch.clone())
            total = time.process_time() - c
            row = dict(clock.cpu)
            rest = "rest: backward, loop" if not update.manual else "rest: loop, gathers, diagnostics"
            row[rest] = total - sum(clock.cpu.values())
            row["total"] = total
            rows.append(row)
        out[name] = rows
    return out


def profile_trpo(cfg, actor, critic, batch, iterations: int) -> list[dict]:
    update, _ = policy_update("trpo", actor, critic, cfg, generator=torch.Generator().manual_seed(2))
    loss = update.loss
    clock = Clock()
    loss._natural_gradient = clock.wrap("conjugate gradient (Fisher-vector products)", loss._natural_gradient)
    loss._objective = clock.wrap(
        "line search (surrogate + KL trials)", loss._objective, when=lambda: not torch.is_grad_enabled()
    )
    loss.policy_step = clock.wrap("policy step", loss.policy_step)
    fit = "_manual_value_fit" if update.manual else "_value_fit"
    setattr(update, fit, clock.wrap("value fit", getattr(update, fit)))
    snapshot = {k: v.clone() for k, v in {**actor.state_dict(), **critic.state_dict()}.items()}
    update(batch.clone())  # warm-up
    rows = []
    for _ in range(iterations):
        actor.load_state_dict({k: snapshot[k] for k in actor.state_dict()})  # the same step every time
        critic.load_state_dict({k: snapshot[k] for k in critic.state_dict()})
        clock.reset()
        c = time.process_time()
        update(batch.clone())
        total = time.process_time() - c
        row = dict(clock.cpu)
        step = row.pop("policy step")
        row["policy gradient, old policy, diagnostics"] = (
            step - row["conjugate gradient (Fisher-vector products)"] - row["line search (surrogate + KL trials)"]
        )
        row["rest"] = total - step - row["value fit"]
        row["total"] = total
        rows.append(row)
    return rows


def _median(rows: list[dict]) -> dict[str, float]:
    return {k: statistics.median(r[k] for r in rows) for k in rows[0]}


def render(raw: dict) -> str:
    def table(title: str, rows: list[dict], steps: int = 0) -> list[str]:
        med = _median(rows)
        total = med.pop("total")
        per_step = f" ({total / steps * 1e6:.0f} µs per minibatch step)" if steps else ""
        lines = [f"**{title}**: {total * 1e3:.1f} ms CPU per iteration{per_step}", "", "| part | CPU ms | share |"]
        lines.append("|---|---|---|")
        lines += [f"| {k} | {v * 1e3:.1f} | {v / total:.0%} |" for k, v in med.items()]
        return [*lines, ""]

    steps = HPARAMS["ppo_epochs"] * (HPARAMS["frames_per_batch"] // HPARAMS["minibatch_size"])
    lines = [
        f"### Where a GAIL iteration's time goes, {ENV}",
        "",
        "2048 frames per batch (8 envs × 256 steps), 64×64 tanh networks; PPO: 10 epochs × 32 minibatches of 64 "
        f"({steps} steps); TRPO: max_kl {TRPO_HPARAMS['max_kl']}, {TRPO_HPARAMS['cg_iters']} CG iterations, "
        f"{TRPO_HPARAMS['critic_epochs']} value epochs of minibatch {TRPO_HPARAMS['critic_minibatch_size']}. CPU "
        f"seconds of this process, median of {raw['iterations']} iterations after a warm-up.",
        "",
        *table("Collection (lean GymVectorCollector)", raw["collection"]),
    ]
    for name, rows in raw["ppo"].items():
        lines += table(f"PPO update, {name}", rows, steps)
    lines += table("TRPO update", raw["trpo"])
    lines += [f"Load (`uptime`) before: {raw['uptime_before']}; after: {raw['uptime_after']}.", f"{raw['stamp']}."]
    lines += [f"Command: `{raw['command']}`", ""]
    return "\n".join(lines)


def _uptime() -> str:
    out = subprocess.run(["uptime"], capture_output=True, text=True, check=False).stdout
    return out.split("load average:")[-1].strip()


def main() -> None:
    p = argparse.ArgumentParser()
    p.add_argument("--iterations", type=int, default=3)
    p.add_argument("--threads", type=int, default=1)
    args = p.parse_args()
    torch.set_num_threads(args.threads)
    before = _uptime()
    cfg, actor, critic, collector, gae = _setup()
    collection = profile_collection(collector, args.iterations)
    batch = _batch(collector, gae)
    ppo = profile_ppo(cfg, actor, critic, batch, args.iterations)
    trpo = profile_trpo(cfg, actor, critic, batch, args.iterations)
    collector.shutdown()
    raw = {
        "command": "python benchmarks/profile_iteration.py " + " ".join(sys.argv[1:]),
        "stamp": stamp(),
        "iterations": args.iterations,
        "uptime_before": before,
        "uptime_after": _uptime(),
        "load_average_at_end": list(os.getloadavg()),
        "collection": collection,
        "ppo": ppo,
        "trpo": trpo,
    }
    write_result("profile_iteration_raw.json", json.dumps(raw, indent=1) + "\n")
    text = render(raw)
    write_result("profile_iteration.md", text)
    print(text)  # noqa: T201 - benchmarks report on stdout


if __name__ == "__main__":
    main()
