"""DAC's sample efficiency: env steps vs expert-normalised score of the off-policy adversarial recipe (recipes/dac).

    python benchmarks/dac.py --env HalfCheetah-v5 --num-demos 4 --seed 0 --total-frames 300000
    python benchmarks/dac.py --env HalfCheetah-v5 --num-demos 4 --seed 0 --total-frames 300000 --render-only

Runs (or continues: ``resume=true`` when the run directory holds a checkpoint) one seeded run of
``recipes/dac/train.py`` under ``runs/benchmarks/``, then writes the raw JSON (``benchmarks/results/dac_raw.json``:
one row per env/demos/seed, its evaluation curve, commit, machine and load) and renders the table
``benchmarks/results/dac.md``. A run stopped early (SIGTERM: the recipe checkpoints and exits) is rendered from its
latest checkpoint, marked unfinished, with the command that continues it; ``--render-only`` renders without
running. The evaluation is the recipe's: deterministic policy, env reward, ``eval_episodes`` episodes every
``eval_interval`` env steps, expert-normalised (0 random, 1 the shipped expert, whose return is reported beside).
"""

from __future__ import annotations

import argparse
import fcntl
import json
import logging
import os
import sys
import time
from pathlib import Path

from _common import RESULTS, ROOT, commit, load_recipe, machine, stamp, write_result

RAW = RESULTS / "dac_raw.json"
#: the recipe's settings for the MuJoCo runs (the config's defaults are sized for Pendulum's fast check)
MUJOCO = ["init_random_frames=10000", "eval_episodes=5", "final_eval_episodes=10", "checkpoint_interval=10000"]


def _run_name(env: str, num_demos: int, seed: int) -> str:
    return f"dac_{env}_demos{num_demos}_seed{seed}"


def _args(a: argparse.Namespace) -> list[str]:
    return [
        f"env={a.env}",
        f"num_demos={a.num_demos}",
        f"seed={a.seed}",
        f"total_frames={a.total_frames}",
        f"buffer_size={min(a.total_frames, 1_000_000)}",
        f"eval_interval={a.eval_interval}",
        *MUJOCO,
        *(
            [f"stop_at_score={a.stop_at_score}", f"stop_patience={a.stop_patience}"]
            if a.stop_at_score is not None
            else []
        ),
        *a.extra,
    ]


def _latest_state(run_dir: Path) -> dict | None:
    from torchrl.checkpoint import Checkpoint

    ckpts = sorted((run_dir / "checkpoints").glob("checkpoint-*"))
    return Checkpoint.read_component(ckpts[-1], "state") if ckpts else None


def _row(a: argparse.Namespace, run_dir: Path, load: list[float]) -> dict | None:
    from torchrl_irl.data import load_metadata

    summary_path = run_dir / "summary.json"
    summary = json.loads(summary_path.read_text()) if summary_path.exists() else None
    state = _latest_state(run_dir)
    if state is None:
        return None
    meta = load_metadata(a.env)
    args = _args(a)
    reached = summary is not None and bool(summary.get("stopped_at_target"))
    finished = summary is not None and (summary["env_steps"] >= a.total_frames or reached)
    return {
        "env": a.env,
        "num_demos": a.num_demos,
        "seed": a.seed,
        "total_frames": a.total_frames,
        "env_steps": int(summary["env_steps"] if finished else state["frames"]),
        "sac_steps": int(summary["sac_steps"] if finished else state["sac_steps"]),
        "finished": finished,
        "stopped_at_target": reached,
        "stop_at_score": a.stop_at_score,
        "stop_patience": a.stop_patience,
        "eval_curve": summary["eval_curve"] if finished else state["eval_curve"],
        "final_normalized_score": summary["normalized_score"] if finished else None,
        "final_eval_return": summary["final_eval_return"] if finished else None,
        "expert_return_mean": meta["expert_return_mean"],
        "random_return_mean": meta["random_return_mean"],
        "wall_time_s": float(summary["wall_time_s"] if finished else state["wall_time_s"]),
        "command": "python recipes/dac/train.py " + " ".join(args),
        "continue_command": "python benchmarks/dac.py " + " ".join(a.argv),
        "run_dir": str(run_dir.relative_to(ROOT) if run_dir.is_relative_to(ROOT) else run_dir),
        "commit": commit(),
        "machine": machine(),
        "load_average_1min": load,
        "date": time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime()),
    }


def _steps_to(curve: list, threshold: float) -> int | None:
    return next((int(frames) for frames, _, score in curve if score >= threshold), None)


def _status(r: dict) -> str:
    if r.get("stopped_at_target"):
        return f"stopped: {r['stop_patience']} evals ≥ {r['stop_at_score']:g}"
    return "finished" if r["finished"] else "unfinished"


def render(rows: list[dict]) -> str:
    lines = [
        "### DAC (off-policy adversarial imitation, SAC + absorbing states): env steps vs expert-normalised score",
        "",
        "Deterministic evaluation on the env reward during training (0 random, 1 the shipped expert). A run marked "
        "*unfinished* stopped before its budget; its `continue` command resumes it bitwise (`resume=true`). A run "
        "*stopped* at its target (`stop_at_score`) ended early once that many evaluations in a row reached it; "
        "its curve ends there.",
        "",
        "| env | demos | seed | expert return | env steps | SAC steps | best score | last score | env steps to 0.9 "
        "| wall s | status |",
        "|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        curve = r["eval_curve"]
        best = max((c[2] for c in curve), default=float("nan"))
        last = curve[-1][2] if curve else float("nan")
        to = _steps_to(curve, 0.9)
        lines.append(
            f"| {r['env']} | {r['num_demos']} | {r['seed']} | {r['expert_return_mean']:.0f} | {r['env_steps']} | "
            f"{r['sac_steps']} | {best:.2f} | {last:.2f} | {to if to is not None else '—'} | {r['wall_time_s']:.0f} | "
            f"{_status(r)} |"
        )
    lines += ["", "Learning curves (env steps: score):", ""]
    for r in rows:
        points = ", ".join(f"{int(f)}: {s:.2f}" for f, _, s in r["eval_curve"])
        lines.append(f"- {r['env']} demos {r['num_demos']} seed {r['seed']}: {points or 'no evaluation yet'}")
    lines += ["", "Commands:", ""]
    for r in rows:
        lines.append(f"- run: `{r['command']}`; continue: `{r['continue_command']}` (commit `{r['commit']}`)")
    loads = ", ".join(f"{r['load_average_1min'][0]:.1f} → {r['load_average_1min'][1]:.1f}" for r in rows)
    lines += ["", f"Load average (1 min, start → end of the last session): {loads}.", "", stamp()]
    return "\n".join(lines) + "\n"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--env", default="HalfCheetah-v5")
    parser.add_argument("--num-demos", type=int, default=4)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--total-frames", type=int, default=300_000)
    parser.add_argument("--eval-interval", type=int, default=10_000)
    parser.add_argument(
        "--stop-at-score", type=float, default=None, help="end a run once --stop-patience evals reach this score"
    )
    parser.add_argument("--stop-patience", type=int, default=2)
    parser.add_argument("--extra", nargs="*", default=[], help="more recipe overrides (key=value)")
    parser.add_argument("--render-only", action="store_true", help="render the raw JSON from the run as it is")
    a = parser.parse_args()
    a.argv = [x for x in sys.argv[1:] if x != "--render-only"]
    logging.basicConfig(level=logging.INFO, format="%(asctime)s %(name)s %(levelname)s %(message)s")
    log_dir = ROOT / "runs" / "benchmarks"
    name = _run_name(a.env, a.num_demos, a.seed)
    run_dir = log_dir / name
    load_start = os.getloadavg()[0]
    if not a.render_only:
        resume = run_dir.exists() and _latest_state(run_dir) is not None
        args = [*_args(a), f"log_dir={log_dir}", f"run_name={name}", "progress=false", f"resume={str(resume).lower()}"]
        from torchrl_irl.trainers import GracefulStop

        try:
            load_recipe("dac").main(args)
        except GracefulStop:
            logging.info("stopped early: rendering the latest checkpoint (continue with the same command)")
    row = _row(a, run_dir, [load_start, os.getloadavg()[0]])
    if row is None:
        raise SystemExit(f"no checkpoint in {run_dir}: nothing to render")
    RESULTS.mkdir(parents=True, exist_ok=True)
    with open(RESULTS / ".dac_raw.lock", "w") as lock:  # runs in parallel each add their row: one writer at a time
        fcntl.flock(lock, fcntl.LOCK_EX)
        rows = json.loads(RAW.read_text()) if RAW.exists() else []
        rows = [r for r in rows if (r["env"], r["num_demos"], r["seed"]) != (a.env, a.num_demos, a.seed)] + [row]
        rows.sort(key=lambda r: (r["env"], r["num_demos"], r["seed"]))
        RAW.write_text(json.dumps(rows, indent=1) + "\n")
        path = write_result("dac.md", render(rows))
    logging.info("wrote %s and %s", RAW, path)


if __name__ == "__main__":
    main()
