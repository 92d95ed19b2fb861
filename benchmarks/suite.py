"""The env suite: each recipe's default command with only ``env=`` changed, on every env of the suite.

    python benchmarks/suite.py --envs Pendulum-v1 CartPole-v1 --recipes gail airl --seeds 0
    python benchmarks/suite.py --render-only            # re-render suite.md from the cells (or suite_raw.json)

Each cell is one (recipe, env, seed): ``python recipes/<recipe>/train.py env=<env>`` in a subprocess, exactly what a
user types, plus only ``seed=`` and the keys that never change a result (``log_dir=``, ``run_name=``, ``resume=``
to continue a stopped cell, ``progress=false``; :data:`ADDED_KEYS`). Whatever the recipe derives from the env
(``torchrl_irl.config.env_defaults``: budget, intervals, absorbing state, collector) it derives itself and logs;
the cell records those lines, the budget from the run's ``config.yaml``, the expert-normalised score and the
expert return it was normalised to (``summary.json``), the wall and CPU time of the subprocess (over every
attempt), the commit, the machine and its load average at the start and end.

Cells live under the results root (``--root``, else ``$TORCHRL_IRL_BENCH_ROOT``, else ``benchmarks/results``;
``benchmarks/_common.py``: :class:`Cells`): a finished cell is kept, a stopped one resumes from its newest checkpoint
(``resume=true``). A recipe that refuses the env (its one ``error:`` line, exit 2) is a finished cell holding that
line. A run that fails outright (a traceback) is recorded in ``failure.json`` beside the cell, shown in the table
with its last log line, and tried again by the next invocation. An env without a shipped expert is a row
"no expert yet", not a silent skip.

Writes ``<root>/suite.md`` (env × recipe matrix: score, budget, wall time, pass/miss against :data:`THRESHOLDS`;
then the misses with their cause, :data:`CAUSES`, and every cell's command, budget, expert return, wall/CPU time,
load and commit) and ``<root>/suite_raw.json`` (every row), re-rendered from all cells under the root.
"""

from __future__ import annotations

import argparse
import json
import logging
import os
import re
import resource
import statistics
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

from _common import ROOT, Cells, add_root_argument, atomic_write, cell_id, machine, results_root, stamp, write_result

logger = logging.getLogger("benchmarks.suite")

NAME = "suite"
#: The suite of issue 24, in table order.
SUITE_ENVS = [
    "Pendulum-v1",
    "CartPole-v1",
    "InvertedPendulum-v5",
    "Reacher-v5",
    "Swimmer-v5",
    "Hopper-v5",
    "HalfCheetah-v5",
    "dm_control/cheetah-run",
    "dm_control/finger-spin",
    "dm_control/ball_in_cup-catch",
]
RECIPES = ["bc", "dagger", "gail", "airl", "dac", "gcl"]
#: Expert-normalised score a recipe's default command must reach on every env (None: reported as measured).
THRESHOLDS: dict[str, float | None] = {"bc": None, "dagger": 0.9, "gail": 0.9, "airl": 0.9, "dac": 0.9, "gcl": 0.7}
#: The overrides a cell adds to ``env=``: the seed, and keys that never change a run's result (where it writes,
#: whether it continues its own checkpoint, the progress bar).
ADDED_KEYS = ("seed", "log_dir", "run_name", "resume", "progress")
#: The budget keys read back from a run's config.yaml, per recipe.
BUDGET_KEYS = {
    "bc": ("num_steps", "num_demos"),
    "dagger": ("num_rounds", "frames_per_round", "num_demos"),
    "gail": ("total_frames", "frames_per_batch", "num_demos"),
    "airl": ("total_frames", "frames_per_batch", "num_demos"),
    "dac": ("total_frames", "frames_per_batch", "num_demos"),
    "gcl": ("total_frames", "frames_per_batch", "num_demos"),
}
#: (recipe, env, seed) -> the cause of a miss, a refusal or a failure, as seen in that cell's log. Facts only.
CAUSES: dict[tuple[str, str, int], str] = {
    ("gcl", "Hopper-v5", 0): "the sampler learns to fall at once, and nothing in the cost update stops it; the "
    "cell was stopped by hand after its 696k evaluation, for memory (GCL's sample bank then kept every trajectory "
    "padded to the 1000-step horizon: 8.1 GB resident, 5.8-7.1 GB checkpoints; it now stores real steps only, "
    "PackedTrajectories, and was not rerun). Its evaluations every 139k frames read -0.007 four times, then 0.030 "
    "(returns 2-114). Its own logs say why: the importance weight of the demonstrations in the partition estimate "
    "(cost/demo_weight) is 1.00 from 160k frames on, so the sampled trajectories carry no weight and their cost is "
    "never raised; a sampled step after a fall (absorbing) costs 0.05, its initial value, while a real step of the "
    "agent costs 2.4-3.0 (reward/raw_running_mean), so ending the episode at once is the sampler's optimum "
    "(gamma 0.999 and the absorbing state are derived). Not the demos' own falls (4 of the 25 end early): with "
    "only non-terminating demos (demo_path=, 10 of the 21) the run is the same, returns 2.0 and 1.8 at 51k and "
    "101k, demo_weight 1.00, absorbing step cost 0.05, real step 2.3",
    ("dac", "Hopper-v5", 0): "not converged in the derived budget, and unsteady: the 5-episode evaluations every "
    "17k frames read "
    "0.10, 0.11, 0.34, 0.60, 0.34, 0.26, the final 10 episodes 0.27 (return 817 ± 280 of the expert's 3004). The "
    "derived budget is 104k frames (12,000 × 8.66 for 1000-step episodes and 3 action dims), 4 demos, absorbing state "
    "(derived: Hopper terminates), one SAC update per frame; benchmarks/results/dac.md's longer Hopper cell (same "
    "demos, 300k frames) read at most 0.20 by 77k frames",
    ("gail", "dm_control/finger-spin", 0): "the budget, before the imitation: the derived 870k frames (122,880 × "
    "7.07 for 1000-step episodes and 2 action dims) are too few for the on-policy learner itself. TRPO on the TRUE "
    "reward with GAIL's policy settings and the same 870k frames (recipes/trpo, gamma 0.99, gae_lambda 0.95, "
    "max_kl 0.02, 8 envs, 64x64 tanh) reads 236, 287, 255, 459, 449 at 145k-727k and 533 at the end (0.59 of the "
    "expert's 909, its final 10 episodes). GAIL follows it more slowly: 0.0, 0.6, 28, 83, 217 at the same points, "
    "234 at 870k and 226 over its final 10 episodes; its "
    "discriminator tells expert from agent at 0.97 accuracy on both sides throughout. A gradient penalty "
    "(gradient_penalty_coeff=10, GAIL's lever on HalfCheetah-v5) did worse: return 0.0 at every evaluation to 582k "
    "(stopped there)",
    ("airl", "dm_control/finger-spin", 0): "the budget, as for GAIL: the evaluations read 0.00, 0.00, 0.20, 0.48, "
    "0.81 at 145k-727k frames, 0.78 at 870k and 0.76 over the final 10 episodes (692 of the expert's 909). The "
    "derived 870k frames are too few for the on-policy learner itself: TRPO on the TRUE reward with the same policy "
    "settings and budget reaches 0.59 (533), below AIRL's own",
    ("dagger", "dm_control/ball_in_cup-catch", 0): "0.894, just below 0.9, and still improving at the last round: "
    "the rounds' validation returns read 0, 574, 394, 736, 583, 972 and the agreement with the expert 0.01, 0.02, "
    "0.36, 0.12, 0.54, 0.94 (5 rounds of 5000 frames, derived). The final 10 episodes read 876 ± 292, as nine "
    "catches at the expert's ~973 and one miss would; more rounds (num_rounds=) not measured",
}
#: env -> what the BC column says of a BC score below the expert's: its cause as the logs show it (compounding error: beside DAgger's row).
BC_NOTES: dict[str, str] = {
    "Hopper-v5": "the 5-episode evaluations during training read 0.96-1.05; some of the final 10 episodes fall "
    "(2554 ± 930), as the expert's own do (3004 ± 510; 4 of its 25 demos fall, after 333-406 steps)",
}

_ENV_DEFAULT = re.compile(r"env default: (\S+?)=(.*)$")


def experts() -> set[str]:
    """The envs with a shipped expert (``torchrl_irl.data.available_experts``)."""
    from torchrl_irl.data import available_experts

    return set(available_experts())


def user_command(recipe: str, env: str) -> list[str]:
    """What the user types: the recipe's default command with ``env=`` changed."""
    return ["python", f"recipes/{recipe}/train.py", f"env={env}"]


def cell_command(recipe: str, env: str, seed: int, cells: Cells) -> list[str]:
    """The cell's command: :func:`user_command` plus ``seed=`` and the result-free keys of :data:`ADDED_KEYS`."""
    name = cell_name(recipe, env, seed)
    return [
        sys.executable,
        str(ROOT / "recipes" / recipe / "train.py"),
        f"env={env}",
        f"seed={seed}",
        *cells.recipe_args(name),  # log_dir=<cell dir> run_name=run resume=<whether a checkpoint is there>
        "progress=false",
    ]


def cell_name(recipe: str, env: str, seed: int) -> str:
    return cell_id(recipe, env, f"seed{seed}")


class CellFailed(RuntimeError):
    """The recipe's run ended with a traceback (not a refusal, not a score): recorded, retried next time."""


def _load() -> list[float]:
    return [round(x, 2) for x in os.getloadavg()]


def _children_cpu() -> float:
    usage = resource.getrusage(resource.RUSAGE_CHILDREN)
    return usage.ru_utime + usage.ru_stime


def _tail(path: Path, lines: int = 25) -> list[str]:
    text = path.read_text(errors="replace").splitlines() if path.exists() else []
    return text[-lines:]


def _read_yaml(path: Path) -> dict:
    import yaml

    return yaml.safe_load(path.read_text()) if path.exists() else {}


def env_default_lines(log: Path) -> dict[str, str]:
    """``{key: "value: why"}`` from the run's ``env default:`` log lines (the last attempt's win)."""
    out: dict[str, str] = {}
    if log.exists():
        for line in log.read_text(errors="replace").splitlines():
            m = _ENV_DEFAULT.search(line)
            if m:
                out[m.group(1)] = m.group(2)
    return out


def budget_text(recipe: str, budget: dict[str, Any]) -> str:
    """A cell's budget in a few characters: ``614k frames`` / ``10k grad steps`` / ``5 rounds × 1000``."""

    def k(n: Any) -> str:
        return f"{n / 1000:.4g}k" if isinstance(n, int | float) and n >= 1000 else str(n)

    if recipe == "bc":
        return f"{k(budget.get('num_steps'))} grad steps"
    if recipe == "dagger":
        return f"{budget.get('num_rounds')} rounds × {k(budget.get('frames_per_round'))} frames"
    return f"{k(budget.get('total_frames'))} frames"


def run_cell(recipe: str, env: str, seed: int, cells: Cells) -> dict:
    """Run one cell's command to its end; its row (finished or refused), else :class:`CellFailed`."""
    name = cell_name(recipe, env, seed)
    folder = cells.cell_dir(name)
    folder.mkdir(parents=True, exist_ok=True)
    cmd = cell_command(recipe, env, seed, cells)
    log = folder / "stdout.log"
    logger.warning("running %s: %s", name, " ".join(cmd))
    load_start, cpu0, t0 = _load(), _children_cpu(), time.perf_counter()
    with open(log, "a") as out:
        out.write(f"\n### {time.strftime('%Y-%m-%d %H:%M:%S UTC', time.gmtime())}: {' '.join(cmd)}\n")
        out.flush()
        proc = subprocess.run(cmd, cwd=ROOT, stdout=out, stderr=subprocess.STDOUT, check=False)
    wall, cpu, load_end = time.perf_counter() - t0, _children_cpu() - cpu0, _load()
    attempts_path = folder / "cpu_attempts.json"
    attempts = json.loads(attempts_path.read_text()) if attempts_path.exists() else []
    attempts.append({"wall_s": wall, "cpu_s": cpu, "load_start": load_start, "load_end": load_end,
                     "returncode": proc.returncode})  # fmt: skip
    atomic_write(attempts_path, json.dumps(attempts, indent=1) + "\n")
    row: dict[str, Any] = {
        "recipe": recipe,
        "env": env,
        "seed": seed,
        "user_command": " ".join(user_command(recipe, env)),
        "command": " ".join(["python", f"recipes/{recipe}/train.py", *cmd[2:]]),
        "wall_time_s": sum(a["wall_s"] for a in attempts),
        "cpu_time_s": sum(a["cpu_s"] for a in attempts),
        "load": [a["load_start"] for a in attempts] + [attempts[-1]["load_end"]],
        "returncode": proc.returncode,
        "machine": machine(),
    }
    tail = _tail(log)
    if proc.returncode != 0:
        errors = [line for line in tail if line.startswith("error: ")]
        if errors and not any(line.startswith("Traceback") for line in tail):
            # the recipe's one-line refusal (torchrl_irl.cli.fail, exit 2); ran_s says whether the pre-check gave it
            return {
                **row,
                "status": "refused",
                "refusal": errors[-1],
                "ran_s": wall,
                "started": cells.run_dir(name).exists(),
            }
        failure = {
            **row,
            "status": "failed",
            "log_tail": tail,
            "at": time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime()),
        }
        atomic_write(folder / "failure.json", json.dumps(failure, indent=1) + "\n")
        raise CellFailed(f"{name}: exit {proc.returncode}; {tail[-1] if tail else 'no output'} (see {log})")
    summary_path = cells.run_dir(name) / "summary.json"
    if not summary_path.exists():
        raise SystemExit(f"{name} stopped before its end (checkpointed): rerun the same command to continue it.")
    (folder / "failure.json").unlink(missing_ok=True)
    summary = json.loads(summary_path.read_text())
    config = _read_yaml(cells.run_dir(name) / "config.yaml")
    budget = {key: config.get(key) for key in BUDGET_KEYS[recipe]}
    budget["env_steps"] = summary.get("env_steps")
    return {
        **row,
        "status": "finished",
        "normalized_score": summary.get("normalized_score"),
        "final_return": summary.get("final_eval_return", summary.get("final_return_mean")),
        "expert_return_mean": summary.get("expert_return_mean"),
        "random_return_mean": summary.get("random_return_mean"),
        "expert_note": summary.get("expert_note"),
        "budget": budget,
        "env_defaults": env_default_lines(log),
        "bc_normalized_score": summary.get("bc_normalized_score"),  # DAgger's round 0 (BC on its own demos)
        "recipe_wall_time_s": summary.get("wall_time_s"),
        "config": config,
    }


def collect(cells: Cells, envs: list[str], shipped: set[str]) -> list[dict]:
    """Every row under the root: finished cells, failed ones (failure.json), and a "no expert yet" row per env."""
    rows = [r for r in cells.rows() if r.get("recipe") in RECIPES]
    done = {r["cell"]["id"] for r in rows}
    if cells.dir.is_dir():
        for path in sorted(cells.dir.glob("*/failure.json")):
            if path.parent.name not in done:
                rows.append(json.loads(path.read_text()))
    rows += [{"env": env, "status": "no_expert"} for env in envs if env not in shipped]
    for row in rows:
        _refresh_expert_note(row)
    return rows


def _refresh_expert_note(row: dict) -> None:
    """The note on the expert a cell was normalised to, in the library's current words: recomputed from the shipped
    expert's metadata (``torchrl_irl.expert_quality.expert_caveat``) when that expert is the one the cell scored
    against (same return), else the note the run itself wrote."""
    from torchrl_irl.data import load_metadata
    from torchrl_irl.expert_quality import expert_caveat

    expert_return = row.get("expert_return_mean")
    if row.get("status") != "finished" or expert_return is None:
        return
    try:
        meta = load_metadata(row["env"])
    except (FileNotFoundError, ValueError):
        return
    if abs(float(meta.get("expert_return_mean", float("nan"))) - float(expert_return)) < 1e-6:
        row["expert_note"] = expert_caveat(meta)


def _fmt_min(seconds: float) -> str:
    return f"{seconds / 60:.1f} min"


def _wall(row: dict) -> float:
    """The cell's wall time over every attempt: its record's (a killed attempt counted to its last heartbeat), else
    the attempts that ended."""
    return row.get("cell", {}).get("wall_time_s", row["wall_time_s"])


def verdict(recipe: str, score: float | None) -> str:
    threshold = THRESHOLDS[recipe]
    if threshold is None:
        return "measured"
    if score is None:
        return "miss"
    return "pass" if score >= threshold else "miss"


def render(rows: list[dict], envs: list[str] = SUITE_ENVS) -> str:
    """The suite table from its rows (:func:`collect`; pure: a test renders a made-up list)."""
    no_expert = {r["env"] for r in rows if r["status"] == "no_expert"}
    cells: dict[tuple[str, str], list[dict]] = {}
    for r in rows:
        if r["status"] != "no_expert":
            cells.setdefault((r["env"], r["recipe"]), []).append(r)
    for runs in cells.values():
        runs.sort(key=lambda r: r["seed"])
    order = list(envs) + sorted({k[0] for k in cells} - set(envs))

    def cell_text(env: str, recipe: str) -> str:
        runs = cells.get((env, recipe))
        if env in no_expert:
            return "no expert yet"
        if not runs:
            return "not run yet"
        if runs[0]["status"] == "refused":
            return f"refused ({'pre-check' if not runs[0].get('started') else 'after start'})"
        finished = [r for r in runs if r["status"] == "finished" and r.get("normalized_score") is not None]
        failed = [r for r in runs if r["status"] == "failed"]
        parts = []
        if finished:
            scores = [r["normalized_score"] for r in finished]
            marks = {verdict(recipe, s) for s in scores}
            mark = "" if marks == {"measured"} else (" ✓" if marks == {"pass"} else " ✗")
            shown = f"{scores[0]:.2f}" if len(scores) == 1 else (
                f"{statistics.fmean(scores):.2f} ({', '.join(f'{s:.2f}' for s in scores)})")  # fmt: skip
            wall = statistics.fmean(_wall(r) for r in finished)
            cpu = statistics.fmean(r["cpu_time_s"] for r in finished)
            budget = budget_text(recipe, finished[0]["budget"])
            parts.append(f"**{shown}**{mark}<br>{budget}, {_fmt_min(wall)} ({_fmt_min(cpu)} CPU)")
        if failed:
            parts.append(f"failed ({len(failed)} seed{'s' if len(failed) > 1 else ''})")
        if recipe == "bc" and env in BC_NOTES:
            parts.append(BC_NOTES[env])
        return "<br>".join(parts) or "no score"

    head = ["env", *[r.upper() if r != "dagger" else "DAgger" for r in RECIPES]]
    lines = [
        "### Every recipe's default command on the env suite",
        "",
        "Each cell: `python recipes/<recipe>/train.py env=<env>` (plus `seed=`, where it writes, `progress=false`), "
        "the final expert-normalised score (0: random policy, 1: the shipped expert; the mean and each seed where "
        "there are several), ✓/✗ against the target (GAIL, AIRL, DAC, DAgger ≥ 0.9; GCL ≥ 0.7; BC as measured), "
        "the budget the recipe chose for the env, and the wall (CPU) time of one run, imports and evaluations included.",
        "",
        "| " + " | ".join(head) + " |",
        "|" + "---|" * len(head),
    ]
    for env in order:
        lines.append(f"| {env} | " + " | ".join(cell_text(env, r) for r in RECIPES) + " |")
    lines.append("")

    misses = []
    for (env, recipe), runs in sorted(cells.items(), key=lambda kv: (order.index(kv[0][0]), RECIPES.index(kv[0][1]))):
        for r in runs:
            key = (recipe, env, r["seed"])
            if r["status"] == "refused":
                what = r["refusal"]
            elif r["status"] == "failed":
                what = f"failed (exit {r['returncode']}): `{(r.get('log_tail') or ['no output'])[-1].strip()[:160]}`"
            elif verdict(recipe, r.get("normalized_score")) == "miss":
                what = (
                    f"{r['normalized_score']:.3f} < {THRESHOLDS[recipe]}"
                    if r.get("normalized_score") is not None
                    else "no score"
                )
            else:
                continue
            misses.append(f"| {env} | {recipe} | {r['seed']} | {what} | {CAUSES.get(key, 'not examined yet')} |")
    if misses:
        lines += ["Misses, refusals and failures, with their cause (from the run's log):", "",
                  "| env | recipe | seed | result | cause |", "|---|---|---|---|---|", *misses, ""]  # fmt: skip

    lines += [
        "Every cell (`benchmarks/suite.py`; raw rows in `benchmarks/results/suite_raw.json`):",
        "",
        "| env | recipe | seed | score | return / expert return | budget (as the recipe chose it) | wall | CPU | "
        "load (start → end) | commit |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    for (env, recipe), runs in sorted(cells.items(), key=lambda kv: (order.index(kv[0][0]), RECIPES.index(kv[0][1]))):
        for r in runs:
            commit = r.get("cell", {}).get("commit", "—")
            load = f"{r['load'][0][0]:.1f} → {r['load'][-1][0]:.1f}" if r.get("load") else "—"
            if r["status"] == "finished":
                score = "—" if r.get("normalized_score") is None else f"{r['normalized_score']:.3f}"
                ret = (
                    f"{r['final_return']:.1f} / {r['expert_return_mean']:.1f}"
                    if r.get("expert_return_mean") is not None
                    else "—"
                )
                demos = r["budget"].get("num_demos")
                budget = budget_text(recipe, r["budget"]) + f", {demos} demo{'' if demos == 1 else 's'}"
            else:
                score, ret, budget = r["status"], "—", "—"
            lines.append(
                f"| {env} | {recipe} | {r['seed']} | {score} | {ret} | {budget} | {_fmt_min(_wall(r))} | "
                f"{_fmt_min(r['cpu_time_s'])} | {load} | `{commit}` |"
            )
    experts_seen: dict[str, set[str]] = {}
    notes: dict[str, str] = {}
    for r in rows:
        if r["status"] == "finished" and r.get("expert_return_mean") is not None:
            experts_seen.setdefault(r["env"], set()).add(f"{r['expert_return_mean']:.1f}")
            if r.get("expert_note"):
                notes[r["env"]] = f" ({r['expert_note']})"
    experts_seen = {env: {", ".join(sorted(v)) + notes.get(env, "")} for env, v in experts_seen.items()}
    if experts_seen:
        lines += ["", "Expert returns the scores are normalised to: " + "; ".join(
            f"{env}: {', '.join(sorted(v))}" for env, v in sorted(experts_seen.items(), key=lambda kv: order.index(kv[0]))
        ) + "."]  # fmt: skip
    machines = sorted({r["machine"] for r in rows if "machine" in r})
    lines += [
        "",
        "Wall time: the cell's over all its attempts (a stopped one to its last heartbeat); CPU time: the recipe's "
        "subprocess (user + system, attempts that ended). Both on a shared 2-core machine beside other jobs, so "
        "wall time follows the load (the 1-minute load average at the start and end of the cell) and CPU time is the "
        f"measure of cost. Machine: {'; '.join(machines) or '—'}. Table rendered at {stamp()}.",
        "",
    ]
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> list[dict]:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--envs", nargs="+", default=SUITE_ENVS)
    parser.add_argument("--recipes", nargs="+", default=RECIPES, choices=RECIPES)
    parser.add_argument("--seeds", nargs="+", type=int, default=[0])
    parser.add_argument("--render-only", action="store_true", help="run nothing: re-render suite.md")
    add_root_argument(parser)
    args = parser.parse_args(argv)
    root = results_root(args.root)
    cells = Cells(NAME, root)
    shipped = experts()
    raw_path = root / f"{NAME}_raw.json"
    if args.render_only and not cells.dir.is_dir() and raw_path.exists():
        rows = [r for r in json.loads(raw_path.read_text()) if r["status"] != "no_expert"]
        rows += [{"env": env, "status": "no_expert"} for env in SUITE_ENVS if env not in shipped]
    else:
        if not args.render_only:
            for env in args.envs:
                if env not in shipped:
                    logger.warning("%s: no shipped expert yet (have %s): its row says so", env, sorted(shipped))
                    continue
                for recipe in args.recipes:
                    for seed in args.seeds:
                        name = cell_name(recipe, env, seed)
                        try:
                            cells.run(name, lambda _, r=recipe, e=env, s=seed: run_cell(r, e, s, cells),
                                      key={"recipe": recipe, "env": env, "seed": seed})  # fmt: skip
                        except CellFailed as err:
                            logger.error("%s", err)
                        rows = collect(cells, sorted(set(SUITE_ENVS) | set(args.envs)), shipped)
                        write_result(raw_path.name, json.dumps(rows, indent=1, default=float) + "\n", root)
                        write_result(f"{NAME}.md", render(rows), root)
        rows = collect(cells, sorted(set(SUITE_ENVS) | set(args.envs)), shipped)
    write_result(raw_path.name, json.dumps(rows, indent=1, default=float) + "\n", root)
    write_result(f"{NAME}.md", render(rows), root)
    logger.warning("wrote %s and %s (%s)", raw_path, root / f"{NAME}.md", cells.report())
    return rows


if __name__ == "__main__":
    logging.basicConfig(level=logging.WARNING, format="%(asctime)s %(message)s")
    main()
