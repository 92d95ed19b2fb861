"""IQ-Learn from one demonstration, online and offline, beside BC from the same demonstration: expert-normalised score.

    python benchmarks/iq_learn.py                                   # Pendulum-v1 and CartPole-v1, seeds 0 1 2
    python benchmarks/iq_learn.py --envs CartPole-v1 --methods iq-offline bc --seeds 0
    python benchmarks/iq_learn.py --root ~/bench                    # keep everything elsewhere
    python benchmarks/iq_learn.py --render-only                     # re-render the table from the finished cells

Each env × method × seed is one cell (``benchmarks/_common.py``: ``Cells``), one command of ``recipes/iq_learn`` or
``recipes/bc`` (``COMMANDS``: the exact overrides), run in this process; a rerun of the same command skips the
finished cells and resumes a stopped one from its checkpoint. Every run uses the first demonstration of the shipped
expert's set only. The score is the mean of the run's final deterministic episodes on the env reward, 0 random and
1 the shipped expert. Writes ``<root>/iq_learn.md`` (the table, with the commit, machine, load and wall time) and
``<root>/iq_learn_raw.json`` (every cell's row, its command, the 1-minute load at its start).
"""

from __future__ import annotations

import argparse
import json
import logging
import os
import statistics
import time

from _common import Cells, add_root_argument, cell_id, load_recipe, results_root, stamp, stop_on_graceful, write_result

from torchrl_irl.data import available_experts

NAME = "iq_learn"
ENVS = ("Pendulum-v1", "CartPole-v1")
METHODS = ("iq-offline", "iq-online", "bc")
_QUIET = ["eval_episodes=5", "final_eval_episodes=10", "checkpoint_interval=100000", "num_threads=1"]
#: (env, method) -> (recipe, overrides besides seed, log_dir, run_name, resume and progress)
COMMANDS: dict[tuple[str, str], tuple[str, list[str]]] = {
    # 1 Pendulum demo = 200 transitions: batches of 128 rows
    ("Pendulum-v1", "iq-offline"): (
        "iq_learn",
        ["env=Pendulum-v1", "num_demos=1", "batch_size=128", "num_steps=3000", "eval_interval=1000", *_QUIET],
    ),
    ("Pendulum-v1", "iq-online"): (
        "iq_learn",
        [
            "env=Pendulum-v1",
            "num_demos=1",
            "online=true",
            "value_loss=value",
            "regularizer=all",
            "alpha=0.05",
            "batch_size=128",
            "num_steps=6000",
            "eval_interval=2000",
            *_QUIET,
        ],
    ),
    ("Pendulum-v1", "bc"): (
        "bc",
        ["env=Pendulum-v1", "num_demos=1", "batch_size=128", "num_steps=5000", "eval_interval=1000000", *_QUIET],
    ),
    # 1 CartPole demo = 500 transitions
    ("CartPole-v1", "iq-offline"): (
        "iq_learn",
        ["env=CartPole-v1", "num_demos=1", "num_steps=300", "eval_interval=100", *_QUIET],
    ),
    ("CartPole-v1", "iq-online"): (
        "iq_learn",
        [
            "env=CartPole-v1",
            "num_demos=1",
            "online=true",
            "value_loss=value",
            "regularizer=all",
            "num_steps=10000",
            "eval_interval=2000",
            *_QUIET,
        ],
    ),
    ("CartPole-v1", "bc"): (
        "bc",
        ["env=CartPole-v1", "num_demos=1", "num_steps=5000", "eval_interval=1000000", *_QUIET],
    ),
}
#: why a row below 0.9 misses, as measured (rendered under the table; the numbers themselves come from the cells)
CAUSES: dict[tuple[str, str], str] = {
    ("Pendulum-v1", "iq-offline"): (
        "one demonstration (200 states) does not cover Pendulum's state space. On those states the actor reproduces "
        "the expert's actions (mean error 0.06 of a range of 4, `benchmarks/iq_learn_offline_diag.py`), so the "
        "Q-function is not exploited off the expert's actions there; on the states of demonstrations it never saw "
        "the error is 0.20 and the swing-up fails. No lever tried (value_loss=v0, no target network, alpha=0.001, "
        "a BC term bc_coef=0.1-100, 256x256 networks) reached BC (docs/algorithms/iq_learn.md, offline continuous "
        "control)"
    ),
    ("Pendulum-v1", "iq-online"): (
        "the budget, as far as measured: 6000 env frames from one demonstration; the evaluations still rise on "
        "seeds 0 and 1 (0.18 to 0.43, 0.12 to 0.38 from 4000 to 6000 frames) and are flat on seed 2 (0.34, 0.35). "
        "The 10-demonstration check of tests/recipes/iq_learn reaches 0.96-1.04 at 15000 frames"
    ),
    ("CartPole-v1", "iq-online"): (
        "seed-dependent and not diagnosed further: seed 2 reaches 1.0 from 6000 frames on, seed 1 only at the last "
        "evaluation, seed 0 rises to 0.2 and falls back (eval_curve in the raw rows). The online settings "
        "(alpha=0.01, batch_size=256 per side, utd_ratio=1, 64x64 soft-Q network) are the offline ones, not tuned "
        "for the online variant"
    ),
}


def _cell(env: str, method: str, seed: int) -> str:
    return cell_id(NAME, env, method, "1demo", f"seed{seed}")


def _command(env: str, method: str) -> str:
    recipe, overrides = COMMANDS[(env, method)]
    return f"python recipes/{recipe}/train.py " + " ".join(overrides)


def _run_cell(cells: Cells, cell: str, recipe, *, env: str, method: str, seed: int) -> dict:
    """One cell: the recipe's run in the cell's directory (resumed from its checkpoint if it has one), its row."""
    load = os.getloadavg()[0]
    overrides = [*COMMANDS[(env, method)][1], f"seed={seed}", "progress=false", *cells.recipe_args(cell)]
    s = stop_on_graceful(lambda: recipe.main(overrides))
    return {
        "env": env,
        "method": method,
        "seed": seed,
        "num_demos": s["num_demos"],
        "demo_transitions": s["demo_transitions"],
        "normalized_score": s["normalized_score"],
        "final_return_mean": s["final_return_mean"],
        "env_steps": s["env_steps"],
        "steps": s["steps"],
        "eval_curve": s.get("eval_curve", []),
        "command": _command(env, method),
        "load_1min": load,
    }


def render(rows: list[dict], *, invocation_s: float | None) -> str:
    lines = [
        "### IQ-Learn from one demonstration, online and offline, beside BC (expert-normalised final score)",
        "",
        "| env | method | command | seeds | scores | mean | env steps | wall time per run |",
        "|---|---|---|---|---|---|---|---|",
    ]
    misses = []
    for env in ENVS:
        for method in METHODS:
            got = sorted((r for r in rows if (r["env"], r["method"]) == (env, method)), key=lambda r: r["seed"])
            if not got:
                continue
            scores = [r["normalized_score"] for r in got]
            mean = statistics.mean(scores)
            wall = statistics.mean(r["cell"]["wall_time_s"] for r in got) / 60
            lines.append(
                f"| {env} | {method} | `{got[0]['command']}` | {', '.join(str(r['seed']) for r in got)} | "
                f"{', '.join(f'{s:.3f}' for s in scores)} | {mean:.3f} | {got[0]['env_steps']} | {wall:.1f} min |"
            )
            if method != "bc" and mean < 0.9 and (env, method) in CAUSES:
                misses.append(f"- {env} {method} ({mean:.2f}): {CAUSES[(env, method)]}")
    if misses:
        lines += ["", "Below 0.9, as measured:", "", *misses]
    commits = sorted({r["cell"]["commit"] for r in rows})
    cpus = sorted({f"{r['cell']['machine']['cpu']}, {r['cell']['machine']['cores']} cores" for r in rows})
    loads = [r["load_1min"] for r in rows]
    spent = "" if invocation_s is None else f"; wall time of this invocation {invocation_s:.0f} s"
    lines += [
        "",
        f"Cells measured at commit(s) {', '.join(f'`{c}`' for c in commits)} on {'; '.join(cpus)}; 1-minute load "
        f"at the start of the runs {min(loads):.1f}-{max(loads):.1f} (a shared 2-core machine: wall times are "
        f"inflated by the load). Rendered at {stamp()}{spent}.",
        "",
    ]
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--envs", nargs="+", choices=ENVS, default=list(ENVS))
    p.add_argument("--methods", nargs="+", choices=METHODS, default=list(METHODS))
    p.add_argument("--seeds", nargs="+", type=int, default=[0, 1, 2])
    p.add_argument("--render-only", action="store_true", help="re-render the table from the finished cells")
    add_root_argument(p)
    a = p.parse_args(argv)
    root = results_root(a.root)
    cells = Cells(NAME, root)
    t0 = time.perf_counter()
    if not a.render_only:
        shipped = available_experts()
        recipes = {}
        for env in a.envs:
            if env not in shipped:
                logging.warning("skipping %s: no shipped expert", env)
                continue
            for method in a.methods:
                recipe = COMMANDS[(env, method)][0]
                mod = recipes.setdefault(recipe, load_recipe(recipe))
                for seed in a.seeds:
                    cell = _cell(env, method, seed)
                    key = {"env": env, "method": method, "seed": seed}
                    row = cells.run(cell, lambda _, m=mod, k=key, c=cell: _run_cell(cells, c, m, **k), key=key)
                    logging.warning("%s %s seed %d: %.3f", env, method, seed, row["normalized_score"])
    raw = [r for r in cells.rows() if (r["env"], r["method"]) in COMMANDS]
    elapsed = None if a.render_only else time.perf_counter() - t0
    write_result(f"{NAME}.md", render(raw, invocation_s=elapsed), root)
    write_result(f"{NAME}_raw.json", json.dumps(raw, indent=1, default=float) + "\n", root)
    return 0


if __name__ == "__main__":
    logging.basicConfig(level=logging.WARNING)
    raise SystemExit(main())
