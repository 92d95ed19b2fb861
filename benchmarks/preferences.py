"""Preference comparisons: recipes/preference vs imitation 1.0.1, same agent env steps and queries, side by side.

    python benchmarks/preferences.py --seeds 0 1 2 --total-frames 61440 --total-comparisons 400   # Pendulum-v1
    python benchmarks/preferences.py --env HalfCheetah-v5 --seeds 0 --total-frames 409600 --total-comparisons 800 \\
        --root DIR                                                      # -> DIR/preferences_halfcheetah.md

Per seed, both run in this invocation, interleaved (imitation first on even seeds, torchrl_irl first on odd ones),
each in a fresh process, with ``uptime`` before and after every run: the CPU is shared, and only what ran in the
same window is compared. ``--ours-seeds`` adds seeds of the recipe alone (it is the cheaper side). imitation runs
in its own venv (``--imitation-python``; its settings and install are in benchmarks/imitation_preferences.py),
torchrl_irl is ``recipes/preference/train.py`` with its defaults and ``total_frames``/``total_comparisons`` set,
plus the env's overrides of :data:`ENVS` on both sides (HalfCheetah-v5: ``gamma=0.99``, as every MuJoCo cell of the
benchmarks). gymnasium 0.29 (imitation's pin) has HalfCheetah-v4, not v5: imitation trains on v4, and before any
run a seeded 1000-step rollout of each side's env is compared step for step (observations, rewards, flags; the
result is kept in the raw JSON and the table's notes); a mismatch stops the benchmark. Both score 10
deterministic episodes on the env reward, normalised with the shipped expert's returns (1 expert, 0 random). CPU
seconds are the child process's own (``RUSAGE_CHILDREN``).

Each implementation × seed is one cell under the results root (``--root``, else ``$TORCHRL_IRL_BENCH_ROOT``, else
``benchmarks/results``; ``benchmarks/_common.py``: ``Cells``): a rerun of the same command skips the finished cells;
a stopped recipe cell resumes from its checkpoint, a stopped imitation cell starts again (imitation keeps no
checkpoint). Writes ``<root>/<name>_raw.json`` and ``<root>/<name>.md`` (``preferences`` for Pendulum-v1,
``preferences_halfcheetah`` for HalfCheetah-v5).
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

HERE = Path(__file__).resolve().parent

#: env -> results stem, imitation's env id (gymnasium 0.29), the overrides of both sides.
ENVS: dict[str, dict] = {
    "Pendulum-v1": {"name": "preferences", "imitation_env": "Pendulum-v1", "ours": [], "imitation": []},
    "HalfCheetah-v5": {
        "name": "preferences_halfcheetah",
        "imitation_env": "HalfCheetah-v4",  # gymnasium 0.29 has no v5; the rollout check compares the two
        "ours": ["env=HalfCheetah-v5", "gamma=0.99"],
        "imitation": ["--gamma", "0.99"],
    },
}


def rollout_check(python: str, ours_env: str, imitation_env: str) -> dict:
    """Roll both sides' envs the same way (imitation_preferences.py ``--rollout-check``) and compare step by step."""
    script = str(HERE / "imitation_preferences.py")
    a = json.loads(run_child([python, script, "--env", imitation_env, "--rollout-check"])[0].stdout.splitlines()[-1])
    b = json.loads(run_child([sys.executable, script, "--env", ours_env, "--rollout-check"])[0].stdout.splitlines()[-1])
    diff = max(abs(x - y) for ra, rb in zip(a["rows"], b["rows"], strict=False) for x, y in zip(ra, rb, strict=True))
    same = len(a["rows"]) == len(b["rows"]) and a["dt"] == b["dt"] and a["horizon"] == b["horizon"] and diff == 0.0
    out = {"imitation_env": imitation_env, "imitation_gymnasium": a["gymnasium"], "ours_env": ours_env,
           "ours_gymnasium": b["gymnasium"], "steps": len(a["rows"]), "dt": [a["dt"], b["dt"]],
           "horizon": [a["horizon"], b["horizon"]], "max_abs_diff": diff, "identical": same}  # fmt: skip
    if not same:
        raise SystemExit(
            f"rollout check: {imitation_env} (gymnasium {a['gymnasium']}) and {ours_env} (gymnasium {b['gymnasium']}) "
            f"differ (max |diff| {diff}, dt {a['dt']} vs {b['dt']}, horizon {a['horizon']} vs {b['horizon']}); "
            "expected identical rollouts. Fix: install the library venv's MuJoCo version in imitation's venv."
        )
    return out


def run_imitation(python: str, env: str, seed: int, frames: int, comparisons: int, extra: list[str]) -> dict:
    cmd = [python, str(HERE / "imitation_preferences.py"), "--env", env, "--seed", str(seed), "--total-timesteps",
           str(frames), "--total-comparisons", str(comparisons), *extra]  # fmt: skip
    proc, wall, cpu = run_child(cmd)
    out = json.loads(proc.stdout.strip().splitlines()[-1])
    out.update(process_wall_s=wall, process_cpu_s=cpu, command=" ".join(cmd[1:]))
    return out


def run_ours(seed: int, frames: int, comparisons: int, extra: list[str], cells: Cells, cell: str) -> dict:
    args = [f"seed={seed}", f"total_frames={frames}", f"total_comparisons={comparisons}", "eval_interval=100000000",
            "progress=false", *extra, *cells.recipe_args(cell)]  # fmt: skip
    _, wall, cpu = run_child([sys.executable, str(ROOT / "recipes" / "preference" / "train.py"), *args])
    summary = json.loads((cells.run_dir(cell) / "summary.json").read_text())
    return {
        "impl": "torchrl_irl",
        "seed": seed,
        "command": summary["command"],
        "queries": summary["queries"],
        "env_steps": summary["env_steps"],
        "agent_timesteps": summary["env_steps"],
        "final_eval_return": summary["final_eval_return"],
        "final_eval_return_std": summary["final_eval_return_std"],
        "normalized_score": summary["normalized_score"],
        "wall_s": summary["wall_time_s"],
        "process_wall_s": wall,
        "process_cpu_s": cpu,
    }


def render(raw: dict) -> str:
    versions = raw["imitation_versions"]
    env = raw.get("env", "Pendulum-v1")
    fragments = "50-step fragments"
    lines = [
        f"### Preference comparisons on {env}: torchrl_irl vs imitation {versions['imitation']}",
        "",
        f"{raw['total_frames']} agent env steps and {raw['total_comparisons']} synthetic comparisons (Boltzmann oracle, "
        f"temperature 1, on the env return of {fragments}; hyperbolic query schedule, 10% up front) per run, "
        f"seeds {', '.join(str(s) for s in raw['seeds'])}, both implementations interleaved in one invocation. Score: 10 "
        "deterministic episodes on the env reward, expert-normalised (0 random, 1 the shipped expert). imitation: SB3 "
        f"{versions['stable_baselines3']} PPO, gymnasium {versions['gymnasium']}, torch {versions['torch']}; its "
        "`env steps` add the rollouts it makes for fragments beyond the agent's own (the recipe cuts its fragments from "
        "the batches it trains on).",
        "",
        "| implementation | normalised score (mean ± std over seeds) | per seed | queries | env steps | CPU s per run | wall s per run |",
        "|---|---|---|---|---|---|---|",
    ]
    for impl in ("torchrl_irl", "imitation"):
        runs = [r for r in raw["runs"] if r["impl"] == impl]
        if not runs:
            continue
        scores = [r["normalized_score"] for r in runs]
        lines.append(
            f"| {impl} | {mean_std(scores)} | {', '.join(f'{s:.2f}' for s in scores)} | {runs[0]['queries']} | "
            f"{round(sum(r['env_steps'] for r in runs) / len(runs))} | {mean_std([r['process_cpu_s'] for r in runs])} | "
            f"{mean_std([r['process_wall_s'] for r in runs])} |"
        )
    lines.append("")
    if env != "Pendulum-v1":
        check = raw["rollout_check"]
        ours_only = sorted(set(raw.get("ours_seeds", [])) - set(raw["seeds"]))
        lines += [
            f"Overrides: torchrl_irl `{' '.join(raw['overrides']['ours'])}`; imitation "
            f"`{' '.join(raw['overrides']['imitation'])}` on {check['imitation_env']} (gymnasium "
            f"{check['imitation_gymnasium']} has no {env}). The rollout check ran first: {check['steps']} steps of "
            f"{check['imitation_env']} (gymnasium {check['imitation_gymnasium']}) and {check['ours_env']} (gymnasium "
            f"{check['ours_gymnasium']}) from the same state with the same actions, max |difference| of observations, "
            f"rewards and flags {check['max_abs_diff']:g}.",
            "",
        ]
        if ours_only:
            lines += [
                f"torchrl_irl seed(s) {', '.join(str(s) for s in ours_only)} ran without an imitation run beside them "
                "(imitation costs several times the CPU); the torchrl_irl row covers every torchrl_irl seed.",
                "",
            ]
        resumed = [r for r in raw["runs"] if r.get("cell", {}).get("attempts", 1) > 1]
        if resumed:
            lines += [
                "Run in more than one attempt (CPU and wall s: the last attempt only): "
                + ", ".join(f"seed {r['seed']} {r['impl']} ({r['cell']['attempts']})" for r in resumed)
                + ".",
                "",
            ]
    return "\n".join(lines + load_and_command_lines(raw, "impl"))


def main() -> None:
    p = argparse.ArgumentParser()
    add_env_seed_arguments(p, ENVS, seeds_help="seeds run by both implementations")
    p.add_argument("--ours-seeds", type=int, nargs="*", default=[], help="more seeds of torchrl_irl alone, run last")
    add_sides_argument(p, "--impls", ["imitation", "torchrl_irl"], "implementations")
    p.add_argument("--total-frames", type=int, default=61440)
    p.add_argument("--total-comparisons", type=int, default=400)
    p.add_argument("--imitation-python", default="/work/venv-imitation/bin/python")
    add_output_arguments(p, render_help="re-render <name>.md from <root>/<name>_raw.json")
    args = p.parse_args()
    spec, root = ENVS[args.env], results_root(args.root)
    name = spec["name"]
    if args.render_only:
        render_from_raw(name, render, root)
        return
    check = None
    if spec["imitation_env"] != args.env:
        check = rollout_check(args.imitation_python, args.env, spec["imitation_env"])
        print(f"rollout check: {check}", flush=True)  # noqa: T201
    meta = json.loads((ROOT / "assets" / "experts" / args.env / "metadata.json").read_text())
    expert, rnd = meta["expert_return_mean"], meta["random_return_mean"]
    cells = Cells(name, root)
    plan = interleaved(args.seeds, ("imitation", "torchrl_irl"))
    plan += [(seed, "torchrl_irl") for seed in args.ours_seeds if seed not in args.seeds]
    runs = []
    for seed, impl in plan:
        if impl not in args.impls:
            continue
        cell = cell_id(impl, args.env, f"{args.total_frames}frames", f"{args.total_comparisons}queries", f"seed{seed}")

        def fn(_: Path, seed=seed, impl=impl, cell=cell) -> dict:
            before = uptime()
            if impl == "imitation":
                res = run_imitation(args.imitation_python, spec["imitation_env"], seed, args.total_frames,
                                    args.total_comparisons, spec["imitation"])  # fmt: skip
                res["normalized_score"] = (res["final_eval_return"] - rnd) / (expert - rnd)
            else:
                res = run_ours(seed, args.total_frames, args.total_comparisons, spec["ours"], cells, cell)
            res.update(uptime_before=before, uptime_after=uptime())
            return res

        res = cells.run(cell, fn, key={"impl": impl, "env": args.env, "seed": seed})
        report_cell(seed, impl, res["normalized_score"], res["process_cpu_s"])
        runs.append(res)
    if not any(r["impl"] == "imitation" for r in runs):
        return  # the table needs both sides: the invocation that runs imitation's cells writes it
    raw = {
        **provenance(bench_command("preferences.py")),
        "env": args.env,
        "seeds": args.seeds,
        "ours_seeds": sorted(set(args.seeds) | set(args.ours_seeds)),
        "total_frames": args.total_frames,
        "total_comparisons": args.total_comparisons,
        "expert_return_mean": expert,
        "random_return_mean": rnd,
        "overrides": {"ours": spec["ours"], "imitation": spec["imitation"]},
        "rollout_check": check,
        "imitation_versions": next(r["versions"] for r in runs if r["impl"] == "imitation"),
        "cells": cells.report(),
        "runs": runs,
    }
    write_tables(name, raw, render, root)


if __name__ == "__main__":
    main()
