"""The density-based reward beside GAIL, seed by seed: Pendulum-v1 (both recipes' default commands) or HalfCheetah-v5
(1M env steps, the adversarial benchmark's HalfCheetah overrides, 25 demos).

    python benchmarks/density.py --seeds 0 1 2                                  # Pendulum-v1 -> density.md
    python benchmarks/density.py --env HalfCheetah-v5 --seeds 0 1 2 --root DIR  # -> DIR/density_halfcheetah.md

Per seed both recipes run in this invocation, interleaved (GAIL first on even seeds), each in a fresh process with
``uptime`` before it, only ``seed=`` changed between seeds: the same demos, policy optimiser, budget and evaluation
(deterministic episodes on the env reward, expert-normalised). The overrides of each env are in :data:`ENVS`, in
the open: on HalfCheetah-v5 they are the adversarial benchmark's (``benchmarks/adversarial.py``, ``PER_ENV``) and
its budget, so the GAIL row is the same command as there and the density row differs from it only in the reward.
The density run's chosen bandwidth and its held-out log-likelihoods are kept.

Each algo × seed is one cell under the results root (``--root``, else ``$TORCHRL_IRL_BENCH_ROOT``, else
``benchmarks/results``; ``benchmarks/_common.py``: ``Cells``): a rerun of the same command skips the finished cells
and resumes a stopped one from its newest checkpoint. Writes ``<root>/<name>_raw.json`` and ``<root>/<name>.md``
(``density`` for Pendulum-v1, ``density_halfcheetah`` for HalfCheetah-v5).
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from _common import (
    ROOT,
    Cells,
    add_env_seed_arguments,
    add_output_arguments,
    add_sides_argument,
    bench_command,
    cell_id,
    interleaved,
    load_and_command_lines,
    mean_std,
    provenance,
    render_from_raw,
    report_cell,
    results_root,
    run_child,
    uptime,
    write_tables,
)

FIELDS = ("final_eval_return", "normalized_score", "env_steps", "wall_time_s", "command", "eval_curve")

#: env -> the results stem, the overrides both recipes get, the ones only GAIL gets, and the table's description.
ENVS: dict[str, dict] = {
    "Pendulum-v1": {
        "name": "density",
        "common": [],
        "gail": [],
        "intro": "Both recipes' default commands: 10 shipped demos, TRPO policy steps, 122880 env steps, the same policy "
        "and evaluation (10 deterministic episodes on the env reward; 0 random, 1 the shipped expert); only `seed=` "
        "changed.",
    },
    "HalfCheetah-v5": {
        "name": "density_halfcheetah",
        # benchmarks/adversarial.py's HalfCheetah-v5 cells: PER_ENV overrides, 25 demos, 1M env steps, eval every 100k
        "common": [
            "env=HalfCheetah-v5",
            "num_demos=25",
            "policy_optimizer=trpo",
            "gamma=0.99",
            "gae_lambda=0.95",
            "lr=3e-4",
            "max_kl=0.01",
            "total_frames=1000000",
            "eval_interval=100000",
        ],  # fmt: skip
        "gail": ["discriminator_batch_size=1024"],
        # CPU: a batch costs 2048 x N kernel evaluations; every 5th demo transition (N = 5000 of the 25 episodes'
        # 25 000) and chunks of 128 query rows make it 0.16 CPU s instead of 1.5 (benchmarks/density_kernel_cost.py;
        # the chunk size changes no number there), i.e. ~80 instead of ~730 CPU s over the 489 batches of a run.
        "density": ["subsample_every=5", "chunk_size=128"],
        "intro": "Both recipes with the overrides of the adversarial benchmark's HalfCheetah-v5 cells (benchmarks/"
        "adversarial.py: `num_demos=25 policy_optimizer=trpo gamma=0.99 gae_lambda=0.95 lr=3e-4 max_kl=0.01 "
        "total_frames=1000000 eval_interval=100000`; GAIL also `discriminator_batch_size=1024`, as there): the 25 "
        "shipped demo episodes, TRPO policy steps, 1001472 env steps (whole batches of 2048), the same policy and "
        "evaluation (10 deterministic episodes on the env reward; 0 random, 1 the shipped expert); only `seed=` "
        "changed. The density run also has `subsample_every=5 chunk_size=128`, for CPU: its kernel sums cost the "
        "number of demo points per query, and every 5th transition of the 25 episodes keeps 5000 of their 25 000 "
        "(GAIL's discriminator reads all of them); the chunk size changes no number.",
    },
}


def run(algo: str, seed: int, extra: list[str], cells: Cells, cell: str) -> dict:
    cmd = [sys.executable, str(ROOT / "recipes" / algo / "train.py"), f"seed={seed}", "progress=false", *extra,
           *cells.recipe_args(cell)]  # fmt: skip
    before_load = uptime()
    # CPU seconds of this attempt's process (a resumed cell: of its last attempt only; cell.attempts says how many)
    _, _, cpu = run_child(cmd)
    summary = json.loads((cells.run_dir(cell) / "summary.json").read_text())
    out = {k: summary[k] for k in FIELDS}
    out.update(algo=algo, seed=seed, cpu_s=cpu, uptime_before=before_load, uptime_after=uptime())
    if "bandwidth_selection" in summary:
        out["bandwidth_selection"] = summary["bandwidth_selection"]
    return out


def _cpu(runs: list[dict]) -> str:
    """Mean ± std CPU s of the runs made in one attempt (a resumed cell's process CPU covers its last attempt)."""
    whole = [r["cpu_s"] for r in runs if r.get("cell", {}).get("attempts", 1) == 1]
    if not whole:
        return "— (resumed)"
    return mean_std(whole) + (f" ({len(whole)} of {len(runs)} runs)" if len(whole) < len(runs) else "")


def render(raw: dict) -> str:
    env = raw.get("env", "Pendulum-v1")
    title = "default commands" if env == "Pendulum-v1" else f"{raw['runs'][0]['env_steps']} env steps per run"
    runs_of = {algo: [r for r in raw["runs"] if r["algo"] == algo] for algo in ("density", "gail")}
    held = runs_of["density"][0]["bandwidth_selection"] if runs_of["density"] else None
    lines = [
        f"### Density-based reward beside GAIL ({env}, {title})",
        "",
        ENVS[env]["intro"]
        + (
            f" Budget here: `total_frames={raw['total_frames']}` instead ({raw['runs'][0]['env_steps']} env steps)."
            if raw.get("total_frames")
            else ""
        )
        + " The density reward is log p_E(s, a), a Gaussian kernel density of the demos' "
        "standardised (s, a), its bandwidth chosen by the log-likelihood of "
        + (
            f"{held['heldout_episodes']} held-out demo episodes."
            if held and "heldout_episodes" in held
            else "2 held-out demo episodes."
        ),
        "",
        "| reward | normalised score (mean ± std over seeds) | per seed | CPU s per run | wall s per run | bandwidth chosen |",
        "|---|---|---|---|---|---|",
    ]
    for algo, name in (("density", "density log p_E(s, a)"), ("gail", "GAIL −log(1 − D)")):
        runs = runs_of[algo]
        if not runs:
            continue
        scores = [r["normalized_score"] for r in runs]
        bw = ", ".join(f"{r['bandwidth_selection']['bandwidth']:g}" for r in runs) if algo == "density" else "—"
        lines.append(
            f"| {name} | {mean_std(scores)} | {', '.join(f'{s:.2f}' for s in scores)} | "
            f"{_cpu(runs)} | {mean_std([r['wall_time_s'] for r in runs])} | {bw} |"
        )
    lines += [
        "",
        "Learning curves (env steps: score, seed mean): "
        + "; ".join(
            f"{algo}: "
            + ", ".join(
                f"{step}: {sum(c[i][2] for c in curves) / len(curves):.2f}" for i, (step, _, _) in enumerate(curves[0])
            )
            for algo in ("density", "gail")
            for curves in [[r["eval_curve"] for r in raw["runs"] if r["algo"] == algo]]
            if curves
        )
        + ".",
        "",
    ]
    if env != "Pendulum-v1" and held is not None:
        lines += [
            "Held-out log-likelihood per bandwidth (seed "
            f"{runs_of['density'][0]['seed']}): "
            + ", ".join(
                f"{b:g}: {ll:.1f}" for b, ll in zip(held["candidates"], held["heldout_log_likelihood"], strict=True)
            )
            + ".",
            "",
        ]
    resumed = [r for r in raw["runs"] if r.get("cell", {}).get("attempts", 1) > 1]
    if resumed:
        lines += [
            "Resumed from a checkpoint (left out of the CPU s column: its process CPU covers the last attempt only): "
            + ", ".join(f"seed {r['seed']} {r['algo']} ({r['cell']['attempts']} attempts)" for r in resumed)
            + ".",
            "",
        ]
    return "\n".join(lines + load_and_command_lines(raw, "algo"))


def main() -> None:
    p = argparse.ArgumentParser()
    add_env_seed_arguments(p, ENVS)
    p.add_argument(
        "--total-frames",
        type=int,
        default=None,
        help="a budget other than the env's (HalfCheetah-v5: 1000000): its own cells and <name>_<k>k.md",
    )
    add_sides_argument(p, "--algos", ["gail", "density"], "recipes")
    add_output_arguments(
        p,
        render_help="re-render <name>.md: from the finished cells under the root (HalfCheetah-v5), or <name>_raw.json",
    )
    args = p.parse_args()
    spec, root = ENVS[args.env], results_root(args.root)
    name = spec["name"] + (f"_{args.total_frames // 1000}k" if args.total_frames else "")
    cells = Cells(spec["name"], root)  # one cell directory per env; a budget's cells carry it in their id and key
    budget = [f"total_frames={args.total_frames}"] if args.total_frames else []
    if args.render_only and not cells.rows():
        render_from_raw(name, render, root)
        return
    command = bench_command("density.py")
    common = [o for o in spec["common"] if not (budget and o.startswith("total_frames="))] + budget
    for seed, algo in interleaved([] if args.render_only else args.seeds, ("gail", "density")):
        if algo not in args.algos:
            continue
        frames = [f"{args.total_frames}frames"] if args.total_frames else []
        cell = cell_id(algo, args.env, *frames, f"seed{seed}")
        extra = common + spec.get(algo, [])

        def fn(_: Path, algo=algo, seed=seed, extra=extra, cell=cell) -> dict:
            return {**run(algo, seed, extra, cells, cell), "bench_command": command}

        res = cells.run(cell, fn, key={"algo": algo, "env": args.env, "seed": seed, "total_frames": args.total_frames})
        report_cell(seed, algo, res["normalized_score"], res["cpu_s"])
    # the table holds every finished cell of this env under the root, whichever invocation ran it
    runs = sorted(
        (
            r
            for r in cells.rows()
            if r["cell"]["key"]["env"] == args.env and r["cell"]["key"].get("total_frames") == args.total_frames
        ),
        key=lambda r: (r["seed"], r["cell"]["finished_at"]),
    )
    commands = sorted({r.get("bench_command", command) for r in runs})
    raw = {
        **provenance("`; `".join(commands) if commands else command),
        "env": args.env,
        "total_frames": args.total_frames,
        "overrides": {
            "common": common,
            "gail": spec.get("gail", []),
            "density": spec.get("density", []),
        },
        "cells": cells.report(),
        "runs": runs,
    }
    if not runs:
        return
    write_tables(name, raw, render, root)


if __name__ == "__main__":
    main()
