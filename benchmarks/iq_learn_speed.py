"""Online continuous IQ-Learn updates per CPU-second: ``IQLearnLoss`` + ``Adam`` + ``SoftUpdate`` against the
written-out step (:class:`~torchrl_irl.trainers.backprop_iq.WrittenOutIQLearn`, ``iq.fast_path``), side by side.

    python benchmarks/iq_learn_speed.py --repeats 3 --updates 400

HalfCheetah-v5 shapes (observation 17, action 6), the recipe's online setting (``value_loss=value``,
``regularizer=all``, target network, ``hidden_sizes=[256,256]``, ``batch_size=256``: 256 expert + 256 agent rows
per update), one thread. Each worker builds what ``recipes/iq_learn/train.py`` builds (``iq_learn_networks``,
``IQLearnLoss``, ``iq_optimizer``, ``SoftUpdate``, ``IQLearnUpdate(fast_path=...)``, ``IQLearnTrainer`` over one
shipped demonstration), fills the agent replay with ``--learning-starts`` frames of TorchRL's ``Collector`` (the
policy, random exploration), then times ``--updates`` calls of the trainer's gradient step (an expert draw, a replay
draw, the update and its logged metrics: everything a frame of ``utd_ratio=1`` costs besides the env step, which is
the same on both paths) after ``--warmup`` untimed ones. Each run is a fresh process; the two paths alternate in
rotating order within each repeat and ``uptime`` is recorded before every run: the CPU is shared, so the per-repeat
ratio is the headline. One more process per path runs ``torch.profiler`` over ``--profile-updates`` updates: where
the time goes (the ops' share of self CPU time and their calls per update). Writes
``benchmarks/results/iq_learn_speed_raw.json`` and ``iq_learn_speed.md``.
"""

from __future__ import annotations

import argparse
import json
import logging
import os
import statistics
import subprocess
import sys
import time
from pathlib import Path

from _common import add_output_arguments, load_average, provenance, render_from_raw, results_root, uptime, write_tables

HERE = Path(__file__).resolve().parent
NAME = "iq_learn_speed"
IMPLS = ("iqlearnloss", "fast")
HIDDEN = [256, 256]
logger = logging.getLogger("benchmarks.iq_learn_speed")


def _trainer(env_id: str, learning_starts: int, seed: int, fast: bool):
    """What recipes/iq_learn/train.py builds for ``online=true value_loss=value regularizer=all``, the replay filled."""
    import warnings

    import torch
    from tensordict.nn import InteractionType
    from torchrl.collectors import Collector
    from torchrl.data import LazyTensorStorage, ReplayBuffer
    from torchrl.objectives import SoftUpdate

    from torchrl_irl.config.iq_learn import IQConfig
    from torchrl_irl.data import load_demo_source, select_episodes
    from torchrl_irl.envs import make_env
    from torchrl_irl.objectives import IQLearnLoss
    from torchrl_irl.trainers import seed_everything
    from torchrl_irl.trainers.iq_learn import IQLearnTrainer, IQLearnUpdate, iq_learn_networks, iq_optimizer

    warnings.filterwarnings("ignore")
    torch.set_num_threads(1)
    seed_everything(seed)
    c = IQConfig(online=True, value_loss="value", regularizer="all", actor_lr=3e-5, hidden_sizes=HIDDEN)
    demos, _ = load_demo_source(env_id)
    demos = select_episodes(demos, 1).exclude(("next", "reward"))
    env = make_env(env_id, seed=seed)
    obs_dim = env.observation_spec["observation"].shape[-1]
    nets = iq_learn_networks(env.action_spec, obs_dim, hidden_sizes=c.hidden_sizes, gamma=c.gamma, alpha=c.alpha)
    loss = IQLearnLoss(
        nets.qvalue,
        nets.actor,
        gamma=c.gamma,
        alpha=c.alpha,
        value_loss=c.value_loss,
        regularizer=c.regularizer,
        regularizer_alpha=c.regularizer_alpha,
        use_target_network=c.use_target_network,
    )
    optim = iq_optimizer(loss, critic_lr=c.critic_lr, actor_lr=c.actor_lr)
    update = IQLearnUpdate(loss, optim, SoftUpdate(loss, tau=c.tau), fast_path=fast)
    if fast and update.fast is None:
        raise RuntimeError("the written-out IQ-Learn step is off (see the log); nothing to measure")
    replay = ReplayBuffer(storage=LazyTensorStorage(learning_starts + 10), batch_size=c.batch_size)
    collector = Collector(
        env,
        nets.policy,
        frames_per_batch=learning_starts,
        total_frames=learning_starts,
        exploration_type=InteractionType.RANDOM,
        auto_register_policy_transforms=False,
    )
    for batch in collector:
        replay.extend(batch.reshape(-1).exclude(("next", "reward"), ("next", "episode_reward")))
    collector.shutdown()
    gen = torch.Generator().manual_seed(seed)
    trainer = IQLearnTrainer(
        update,
        demos,
        num_steps=learning_starts + 1,
        batch_size=c.batch_size,
        generator=gen,
        make_collector=lambda remaining: iter(()),  # never called: the benchmark calls the gradient step itself
        agent_replay=replay,
    )
    return trainer


def worker_rate(impl: str, env_id: str, updates: int, warmup: int, learning_starts: int, seed: int) -> dict:
    import torch
    import torchrl

    trainer = _trainer(env_id, learning_starts, seed, fast=impl == "fast")
    for _ in range(warmup):
        trainer._gradient_step()
    start = (time.process_time(), time.perf_counter())
    for _ in range(updates):
        metrics = trainer._gradient_step()  # IQLearnTrainer's line, once per frame at utd_ratio=1
    cpu, wall = time.process_time() - start[0], time.perf_counter() - start[1]
    return {
        "impl": impl,
        "updates": updates,
        "cpu_s": cpu,
        "wall_s": wall,
        "final_loss_critic": metrics["train/loss_critic"],
        "versions": {"torchrl": torchrl.__version__, "torch": torch.__version__},
    }


def worker_profile(impl: str, env_id: str, updates: int, learning_starts: int, seed: int) -> dict:
    """``torch.profiler`` over ``updates`` gradient steps: the top ops by self CPU time, with calls per update."""
    from torch.profiler import profile

    trainer = _trainer(env_id, learning_starts, seed, fast=impl == "fast")
    for _ in range(5):
        trainer._gradient_step()
    with profile() as prof:
        for _ in range(updates):
            trainer._gradient_step()
    events = prof.key_averages()
    total = sum(e.self_cpu_time_total for e in events)
    top = sorted(events, key=lambda e: e.self_cpu_time_total, reverse=True)[:12]
    rows = [
        {"op": e.key, "self_cpu_share": e.self_cpu_time_total / total, "calls_per_update": e.count / updates}
        for e in top
    ]
    count = {e.key: e.count / updates for e in events}
    return {
        "impl": impl,
        "updates": updates,
        "top": rows,
        "matmuls_per_update": sum(count.get(k, 0.0) for k in ("aten::mm", "aten::addmm", "aten::bmm")),
    }


def run_worker(args: list[str]) -> dict:
    env = {**os.environ, "OMP_NUM_THREADS": "1", "MKL_NUM_THREADS": "1"}
    env["PYTHONPATH"] = os.pathsep.join([str(HERE.parent), env.get("PYTHONPATH", "")]).rstrip(os.pathsep)
    cmd = [sys.executable, str(Path(__file__).resolve()), "--worker", *args]
    proc = subprocess.run(cmd, capture_output=True, text=True, check=False, env=env)
    if proc.returncode != 0:
        raise RuntimeError(f"worker failed ({' '.join(cmd)}):\n{proc.stderr[-3000:]}")
    return json.loads(proc.stdout.strip().splitlines()[-1])


def summarise(runs: list[dict]) -> dict:
    rate = {impl: [r["updates_per_cpu_s"] for r in runs if r["impl"] == impl] for impl in IMPLS}
    by_rep: dict[int, dict[str, float]] = {}
    for r in runs:
        by_rep.setdefault(r["repeat"], {})[r["impl"]] = r["updates_per_cpu_s"]
    ratios = [v["fast"] / v["iqlearnloss"] for v in by_rep.values()]
    return {
        "updates_per_cpu_s": {k: {"mean": statistics.mean(v), "min": min(v), "max": max(v)} for k, v in rate.items()},
        "fast/iqlearnloss": {"per_repeat": ratios, "mean": statistics.mean(ratios)},
    }


def render(raw: dict) -> str:
    s = raw["summary"]
    rate = s["updates_per_cpu_s"]
    names = {
        "iqlearnloss": "IQLearnLoss + Adam + SoftUpdate (`iq.fast_path=false`)",
        "fast": "written out (`iq.fast_path=true`)",
    }
    lines = [
        f"Online continuous IQ-Learn updates per CPU-second, {raw['env']} shapes (obs 17, act 6), 256×256 MLPs, "
        f"{raw['batch_size']} expert + {raw['batch_size']} agent rows, `value_loss=value regularizer=all`, target "
        f"network; {raw['updates']} timed trainer gradient steps per run after {raw['warmup']} untimed, one thread, "
        f"a fresh process per run, {raw['repeats']} repeats in rotating order.",
        "",
        "| path | updates / CPU-s (mean) | min | max |",
        "|---|---|---|---|",
    ]
    for impl in IMPLS:
        r = rate[impl]
        lines.append(f"| {names[impl]} | {r['mean']:.1f} | {r['min']:.1f} | {r['max']:.1f} |")
    ratio = s["fast/iqlearnloss"]
    per = ", ".join(f"{x:.2f}" for x in ratio["per_repeat"])
    lines += ["", f"Speed-up (same repeat, fast / IQLearnLoss): {ratio['mean']:.2f}× (per repeat: {per}).", ""]
    prof = raw.get("profile")
    if prof:
        lines += [
            f"Where the time goes (`torch.profiler`, {prof[0]['updates']} updates per path, top ops by self CPU "
            "time; calls per update):",
            "",
            "| path | matmuls / update | top ops (share of self CPU, calls / update) |",
            "|---|---|---|",
        ]
        for p in prof:
            ops = "; ".join(
                f"`{t['op']}` {100 * t['self_cpu_share']:.0f} % ({t['calls_per_update']:g})" for t in p["top"][:8]
            )
            lines.append(f"| {p['impl']} | {p['matmuls_per_update']:g} | {ops} |")
        lines.append("")
    loads = "; ".join(f"r{r['repeat']} {r['impl']}: {load_average(r['uptime_before'])}" for r in raw["runs"])
    lines += [
        f"Load (`uptime`) before each run: {loads}. The machine is shared: compare within a repeat.",
        f"{raw['stamp']}.",
        f"Command: `{raw['command']}`",
        "",
    ]
    return "\n".join(lines)


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--env", default="HalfCheetah-v5")
    p.add_argument("--updates", type=int, default=400, help="timed gradient steps per run")
    p.add_argument("--warmup", type=int, default=20, help="untimed gradient steps before the timed ones")
    p.add_argument("--learning-starts", type=int, default=1000, help="collector frames in the agent replay")
    p.add_argument("--repeats", type=int, default=3)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--profile-updates", type=int, default=30, help="profiled gradient steps per path (0: none)")
    add_output_arguments(p, render_help="re-render iq_learn_speed.md from the raw JSON")
    p.add_argument("--worker", nargs="+", help=argparse.SUPPRESS)
    args = p.parse_args()
    if args.worker:
        kind, impl, env_id, *nums = args.worker
        if kind == "rate":
            res = worker_rate(impl, env_id, *map(int, nums))
        else:
            res = worker_profile(impl, env_id, *map(int, nums))
        print(json.dumps(res))  # noqa: T201 - the worker's one line for the driver
        return
    root = results_root(args.root)
    if args.render_only:
        render_from_raw(NAME, render, root)
        return
    runs = []
    for rep in range(args.repeats):
        order = list(IMPLS[rep % len(IMPLS) :] + IMPLS[: rep % len(IMPLS)])
        for impl in order:
            before = uptime()
            nums = [args.updates, args.warmup, args.learning_starts, args.seed]
            res = run_worker(["rate", impl, args.env, *map(str, nums)])
            res.update(repeat=rep, updates_per_cpu_s=res["updates"] / res["cpu_s"], uptime_before=before)
            res["uptime_after"] = uptime()
            logger.warning("repeat %d %s: %.1f updates per CPU-s", rep, impl, res["updates_per_cpu_s"])
            runs.append(res)
    profiles = []
    if args.profile_updates > 0:
        for impl in IMPLS:
            nums = [args.profile_updates, args.learning_starts, args.seed]
            profiles.append(run_worker(["profile", impl, args.env, *map(str, nums)]))
    raw = {
        **provenance("python benchmarks/iq_learn_speed.py " + " ".join(sys.argv[1:])),
        "env": args.env,
        "updates": args.updates,
        "warmup": args.warmup,
        "learning_starts": args.learning_starts,
        "repeats": args.repeats,
        "batch_size": 256,
        "runs": runs,
        "profile": profiles,
        "summary": summarise(runs),
    }
    write_tables(NAME, raw, render, root)


if __name__ == "__main__":
    logging.basicConfig(level=logging.WARNING)
    main()
