"""GAIL-PPO iterations: torchrl_irl (lean collector + PPO fast path) vs HumanCompatibleAI imitation 1.0.1, side by side.

    python benchmarks/vs_imitation.py --rounds 4 --repeats 3

Both implementations run in the same invocation, interleaved (imitation first on even repeats, torchrl_irl first
on odd ones), each repeat in a fresh process, with ``uptime`` recorded before and after every run: the CPU is
shared, and only what ran in the same window is compared. imitation runs in its own venv (``--imitation-python``,
default ``/work/venv-imitation/bin/python``; see benchmarks/imitation_gail.py for its install and its SB3
settings, which are benchmarks/throughput.py's HPARAMS). torchrl_irl's side is ``throughput.run_mode("lean")``.

Steps per CPU-second (process CPU time) is the headline: on a loaded machine wall time also counts the time the
process waited for a core. Writes ``benchmarks/results/vs_imitation_raw.json`` (every run, with the commit and the
machine) and ``vs_imitation.md`` rendered from it.
"""

from __future__ import annotations

import argparse
import json
import logging
import multiprocessing
import subprocess
import sys
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import torch
from _common import RESULTS, commit, machine, stamp, write_result
from throughput import HPARAMS, raw_gym_steps_per_s, run_mode

logger = logging.getLogger("benchmarks.vs_imitation")
HERE = Path(__file__).resolve().parent


def uptime() -> str:
    return subprocess.run(["uptime"], capture_output=True, text=True, check=False).stdout.strip()


def run_imitation(python: str, env_id: str, rounds: int) -> dict:
    cmd = [python, str(HERE / "imitation_gail.py"), "--env", env_id, "--rounds", str(rounds)]
    proc = subprocess.run(cmd, capture_output=True, text=True, check=False)
    if proc.returncode != 0:
        raise RuntimeError(f"imitation baseline failed ({' '.join(cmd)}):\n{proc.stderr[-3000:]}")
    return json.loads(proc.stdout.strip().splitlines()[-1])


def run_ours(pool: ProcessPoolExecutor, env_id: str, rounds: int) -> dict:
    res = pool.submit(run_mode, "lean", env_id, rounds).result()
    raw = pool.submit(raw_gym_steps_per_s, env_id).result()
    frames = HPARAMS["frames_per_batch"]
    return {
        "impl": "torchrl_irl",
        "env": env_id,
        "frames_per_round": frames,
        "median_wall_s": sum(res["wall"].values()),
        "median_cpu_s": sum(res["cpu"].values()),
        "stage_wall_s": res["wall"],
        "stage_cpu_s": res["cpu"],
        "steps_per_s": res["steps_per_s"],
        "steps_per_cpu_s": res["steps_per_cpu_s"],
        "raw_gym_steps_per_s": raw[0],
        "raw_gym_steps_per_cpu_s": raw[1],
        "ppo_fast_path": res["ppo_fast_path"],
    }


def summarise(runs: list[dict]) -> dict:
    out = {}
    for impl in ("torchrl_irl", "imitation"):
        mine = [r for r in runs if r["impl"] == impl]
        out[impl] = {
            "best_steps_per_s": max(r["steps_per_s"] for r in mine),
            "best_steps_per_cpu_s": max(r["steps_per_cpu_s"] for r in mine),
            "best_raw_gym_steps_per_cpu_s": max(r["raw_gym_steps_per_cpu_s"] for r in mine),
        }
    ours, theirs = out["torchrl_irl"], out["imitation"]
    out["ratio_per_cpu_s"] = ours["best_steps_per_cpu_s"] / theirs["best_steps_per_cpu_s"]
    out["ratio_wall"] = ours["best_steps_per_s"] / theirs["best_steps_per_s"]
    return out


def render(raw: dict) -> str:
    s = raw["summary"]
    lines = [
        f"### GAIL-PPO iteration throughput: torchrl_irl vs imitation {raw['imitation_versions']['imitation']}",
        "",
        f"One iteration = 2048 frames (8 envs × 256 steps) + 10 PPO epochs of minibatch 64 (64×64 tanh networks) + "
        f"{HPARAMS['num_discriminator_updates']} discriminator updates of {HPARAMS['discriminator_batch_size']} per "
        f"side; {raw['rounds']} timed iterations after one warm-up, {raw['repeats']} interleaved repeats in one "
        "invocation, best repeat reported. imitation: SB3 "
        f"{raw['imitation_versions']['stable_baselines3']} PPO on a DummyVecEnv, gymnasium "
        f"{raw['imitation_versions']['gymnasium']} ({raw['imitation_env']}), torch {raw['imitation_versions']['torch']}; "
        f"torchrl_irl: lean collector + PPO fast path ({raw['env']}), torch {torch.__version__}. CPU seconds are the "
        "process's own (both run in one process each).",
        "",
        "| implementation | env steps per CPU-s | env steps/s (wall) | raw gymnasium steps per CPU-s (same process) |",
        "|---|---|---|---|",
    ]
    for impl in ("torchrl_irl", "imitation"):
        r = s[impl]
        lines.append(
            f"| {impl} | **{r['best_steps_per_cpu_s']:.0f}** | {r['best_steps_per_s']:.0f} | "
            f"{r['best_raw_gym_steps_per_cpu_s']:.0f} |"
        )
    lines += [
        f"| **ratio** | **{s['ratio_per_cpu_s']:.2f}×** | {s['ratio_wall']:.2f}× | |",
        "",
        "Load (`uptime`) before each run: "
        + "; ".join(f"{r['impl']}: {r['uptime_before'].split('load average:')[-1].strip()}" for r in raw["runs"])
        + ".",
        f"{raw['stamp']}.",
        f"Command: `{raw['command']}`",
        "",
    ]
    return "\n".join(lines)


def main() -> None:
    p = argparse.ArgumentParser()
    p.add_argument("--env", default="HalfCheetah-v5")
    p.add_argument("--imitation-env", default="HalfCheetah-v4", help="gymnasium 0.29 has no v5 (same MuJoCo model)")
    p.add_argument("--imitation-python", default="/work/venv-imitation/bin/python")
    p.add_argument("--rounds", type=int, default=4)
    p.add_argument("--repeats", type=int, default=3)
    p.add_argument("--render-only", action="store_true", help="re-render vs_imitation.md from the raw JSON")
    args = p.parse_args()
    if args.render_only:
        write_result("vs_imitation.md", render(json.loads((RESULTS / "vs_imitation_raw.json").read_text())))
        return
    torch.set_num_threads(1)
    runs: list[dict] = []
    ctx = multiprocessing.get_context("spawn")
    with ProcessPoolExecutor(
        max_workers=1, mp_context=ctx, max_tasks_per_child=2, initializer=torch.set_num_threads, initargs=(1,)
    ) as pool:
        for rep in range(args.repeats):
            order = ["imitation", "torchrl_irl"] if rep % 2 == 0 else ["torchrl_irl", "imitation"]
            for impl in order:
                before = uptime()
                if impl == "imitation":
                    res = run_imitation(args.imitation_python, args.imitation_env, args.rounds)
                else:
                    res = run_ours(pool, args.env, args.rounds)
                res.update(repeat=rep, uptime_before=before, uptime_after=uptime())
                logger.warning(
                    "repeat %d %s: %.0f steps per CPU-s, %.0f steps/s",
                    rep,
                    impl,
                    res["steps_per_cpu_s"],
                    res["steps_per_s"],
                )
                runs.append(res)
    imitation_versions = next(r["versions"] for r in runs if r["impl"] == "imitation")
    raw = {
        "commit": commit(),
        "machine": machine(),
        "stamp": stamp(),
        "command": "python benchmarks/vs_imitation.py " + " ".join(sys.argv[1:]),
        "env": args.env,
        "imitation_env": args.imitation_env,
        "rounds": args.rounds,
        "repeats": args.repeats,
        "hparams": {k: list(v) if isinstance(v, tuple) else v for k, v in HPARAMS.items()},
        "imitation_versions": imitation_versions,
        "runs": runs,
        "summary": summarise(runs),
    }
    RESULTS.mkdir(parents=True, exist_ok=True)
    (RESULTS / "vs_imitation_raw.json").write_text(json.dumps(raw, indent=2))
    text = render(raw)
    print(text)  # noqa: T201 - benchmarks report on stdout
    write_result("vs_imitation.md", text)


if __name__ == "__main__":
    logging.basicConfig(level=logging.WARNING)
    main()
