"""What each recipe's default command gives: ``python recipes/<algo>/train.py seed=<s>``, nothing else changed.

    python benchmarks/defaults.py                                  # every recipe below, seeds 0 1 2
    python benchmarks/defaults.py --recipes gail airl --seeds 0 1 2 --jobs 2 --reuse

Each run is the recipe's own default command in a subprocess (only ``seed=``, ``log_dir=`` and, where the recipe
has it, ``progress=false`` are added: none of them changes the result). The headline number of each recipe
(expert-normalised score, success rate, EVD, return) is read from its ``summary.json`` and written, with the
run's commit, machine, wall time, command and the recipe's config as it was, to
``<root>/defaults_raw.json`` (the results root: ``--root``, else ``$TORCHRL_IRL_BENCH_ROOT``, else
``benchmarks/results``). Each recipe × seed × result-changing config is one cell (``benchmarks/_common.py``: its run
kept under ``<root>/runs/defaults/``): a rerun of the same command skips the finished cells and resumes a stopped
one from its checkpoint; a recipe whose config changed is a new cell, so it is measured again. ``defaults.md`` is the table of docs/getting-started.md (and README's headline table). ``tests/test_benchmark_claims.py``
fails when a recipe's ``config.yaml`` no longer matches the config its row was measured with (rerun this
benchmark for that recipe), so the "default command gives" numbers cannot drift from the defaults.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import logging
import statistics
import subprocess
import sys
import time

from _common import RESULTS, ROOT, Cells, add_root_argument, cell_id, commit, machine, results_root, stamp, write_result
from omegaconf import OmegaConf

from torchrl_irl.config import RENAMED, flat_config, load
from torchrl_irl.config.env_defaults import profile_env
from torchrl_irl.config.render import recipe_config_class, typed_recipes

#: recipe -> (summary key of its headline number, what it is, higher is better)
METRICS = {
    "gail": ("normalized_score", "expert-normalised score", True),
    "airl": ("normalized_score", "expert-normalised score", True),
    "gcl": ("normalized_score", "expert-normalised score", True),
    "bc": ("normalized_score", "expert-normalised score", True),
    "dagger": ("normalized_score", "expert-normalised score", True),
    "conditional": ("success_mean", "success rate (mean over commands)", True),
    "maxent": ("evd", "expected value difference", False),
    "trpo": ("final_eval_return", "return (true reward)", True),
    "gps": ("fraction_of_ilqr", "policy alone / iLQR, normalised return", True),
    "dac": ("normalized_score", "expert-normalised score", True),
}
#: Config keys that never change a run's result: they may differ between the measured and the current config.
NON_RESULT_KEYS = frozenset(
    {
        "num_threads",
        "progress",
        "video_max_steps",  # the length of the rendered TensorBoard episode (video=true only); training never reads it
        "log_dir",
        "run_name",
        "checkpoint_dir",
        "checkpoint_interval",
        "resume",
        "resume_override",
        "overwrite",
        "device",
    }
)
#: A key added to a recipe after its row was measured is the same run if its default is one of these (the new
#: feature is off by default); any other new value, or a changed or removed key, needs a new measurement.
OFF = (None, False, 0, 0.0, "", [])
RAW = RESULTS / "defaults_raw.json"
#: recipe -> {(key, value): keys unread while key == value}; the pair itself is dropped too (the run as measured
#: before the key existed). Only for keys added after a row was measured.
UNREAD_UNDER: dict[str, dict[tuple[str, object], tuple[str, ...]]] = {
    "trpo": {("policy_optimizer", "trpo"): ()},  # the shared policy group's choice; TRPO's recipe accepts only trpo
    "dac": {
        ("discriminator", "gail"): ("state_only", "g_hidden_sizes", "h_hidden_sizes", "action_bound_eps"),
        ("stop_at_score", None): ("stop_patience",),
        # auto is the lean collector on the default's gymnasium env: the one collector DAC had when it was measured
        ("collector", "auto"): (),
    },
    "conditional": {("observation", "state"): ("image_size", "frame_stack", "conv_channels", "feature_dim")},
}
#: recipe -> keys read on discrete actions only (``recipes/dac``'s soft-Q temperature): dropped while the default's
#: env has continuous actions (the run as measured before the key existed).
DISCRETE_ONLY: dict[str, tuple[str, ...]] = {"dac": ("soft_q_alpha",)}


def recipe_defaults(recipe: str) -> dict:
    """The recipe's default config, flat (command-line names): its typed ``Config`` class, else its config.yaml."""
    train = ROOT / "recipes" / recipe / "train.py"
    if train in typed_recipes(ROOT / "recipes"):
        return flat_config(load(recipe_config_class(train), []))
    return OmegaConf.to_container(OmegaConf.load(ROOT / "recipes" / recipe / "config.yaml"), resolve=True)


def result_config(recipe: str) -> dict:
    """The recipe's default config without the keys that cannot change its result.

    ``collector: auto`` is written as what it resolves to for a gymnasium id (``lean``), so that a row measured
    with ``collector: lean`` stays the same run. Keys one choice leaves unread are dropped while it holds
    (:data:`UNREAD_UNDER`: ``recipes/dac``'s AIRL options under its default ``discriminator: gail``, the DAC it
    always was).
    """
    out = {k: v for k, v in recipe_defaults(recipe).items() if k not in NON_RESULT_KEYS}
    for (key, value), unread in UNREAD_UNDER.get(recipe, {}).items():
        if out.get(key) == value:
            out = {k: v for k, v in out.items() if k not in (key, *unread)}
    if DISCRETE_ONLY.get(recipe):
        profile = profile_env(str(out.get("env", "")))
        if profile is not None and not profile.discrete:
            out = {k: v for k, v in out.items() if k not in DISCRETE_ONLY[recipe]}
    if out.get("collector") == "auto" and not str(out.get("env", "")).startswith("dm_control/"):
        out["collector"] = "lean"
    if recipe == "dagger" and out.get("collector") == "torchrl":
        out["collector"] = None  # DAgger's in-process Collector, written null before the key took the shared name
    return out


def config_changes(measured: dict, now: dict) -> list[str]:
    """The keys whose value differs between a row's config and today's (a new key set to an OFF default is not).

    A key the recipe has renamed since (:data:`torchrl_irl.config.RENAMED`) is compared under its new name.
    """
    measured = {RENAMED[k] if k in RENAMED and k not in now else k: v for k, v in measured.items()}
    changed = [k for k in sorted(set(measured) | set(now)) if k in measured and now.get(k) != measured[k]]
    changed += [k for k in sorted(set(now) - set(measured)) if now[k] not in OFF]
    return changed


def default_command(recipe: str, seed: int) -> list[str]:
    args = [f"seed={seed}"]
    if "progress" in recipe_defaults(recipe):
        args.append("progress=false")
    return args


def cell_name(recipe: str, seed: int) -> str:
    """The cell of a recipe's default command: its config (result-changing keys) is part of the name."""
    digest = hashlib.sha256(json.dumps(result_config(recipe), sort_keys=True, default=str).encode()).hexdigest()
    return cell_id(recipe, f"seed{seed}", f"config-{digest[:10]}")


def run_one(recipe: str, seed: int, cells: Cells) -> dict:
    args = default_command(recipe, seed)
    name = cell_name(recipe, seed)
    log_dir = cells.cell_dir(name)
    log_dir.mkdir(parents=True, exist_ok=True)
    # where the run lives and whether it continues a checkpoint do not change its result (NON_RESULT_KEYS)
    cmd = [sys.executable, str(ROOT / "recipes" / recipe / "train.py"), *args, *cells.recipe_args(name)]
    logging.info("run: %s", " ".join(cmd))
    t0 = time.perf_counter()
    with open(log_dir / "stdout.log", "a") as out:
        proc = subprocess.run(cmd, cwd=ROOT, stdout=out, stderr=subprocess.STDOUT, check=False)
    wall = time.perf_counter() - t0
    if proc.returncode != 0:
        raise RuntimeError(f"{recipe} seed {seed} failed (rc {proc.returncode}); see {log_dir / 'stdout.log'}")
    if not (cells.run_dir(name) / "summary.json").exists():
        raise SystemExit(f"{recipe} seed {seed} stopped before its end (checkpointed): rerun the same command.")
    summary = json.loads((cells.run_dir(name) / "summary.json").read_text())
    key, what, _ = METRICS[recipe]
    return {
        "recipe": recipe,
        "seed": seed,
        "env": summary.get("env"),
        "metric": key,
        "metric_description": what,
        "value": float(summary[key]),
        "wall_time_s": wall,
        "command": f"python recipes/{recipe}/train.py " + " ".join(args),
        "commit": commit(),
        "machine": machine(),
        "date": time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime()),
        "config": result_config(recipe),
    }


def _fmt(x: float) -> str:
    return f"{x:.0f}" if abs(x) >= 100 else f"{x:.3g}"


def render(rows: list[dict]) -> str:
    by_recipe: dict[str, list[dict]] = {}
    for row in sorted(rows, key=lambda r: (list(METRICS).index(r["recipe"]), r["seed"])):
        by_recipe.setdefault(row["recipe"], []).append(row)
    lines = [
        "### What each default command gives",
        "",
        "| command | env | measure | per seed | mean | wall time per run | commit |",
        "|---|---|---|---|---|---|---|",
    ]
    for recipe, runs in by_recipe.items():
        values = [r["value"] for r in runs]
        seeds = ", ".join(f"{r['seed']}: {_fmt(r['value'])}" for r in runs)
        mean = statistics.fmean(values)
        commits = ", ".join(sorted({f"`{r['commit']}`" for r in runs}))
        wall = statistics.fmean(r["wall_time_s"] for r in runs)
        lines.append(
            f"| `python recipes/{recipe}/train.py` | {runs[0]['env']} | {runs[0]['metric_description']} | {seeds} | "
            f"{_fmt(mean)} | {wall / 60:.1f} min | {commits} |"
        )
    machines = sorted({r["machine"] for r in rows})
    lines += [
        "",
        "Each row: the recipe's default command with only `seed=` changed (`benchmarks/defaults.py`; raw runs with "
        "their config in `benchmarks/results/defaults_raw.json`). Wall times are on the shared 2-core machine, often "
        f"beside other jobs. Machine: {'; '.join(machines)}. Table rendered at {stamp()}.",
        "",
    ]
    return "\n".join(lines)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--recipes", nargs="+", default=list(METRICS), choices=list(METRICS))
    parser.add_argument("--seeds", nargs="+", type=int, default=[0, 1, 2])
    parser.add_argument("--reuse", action="store_true", help="keep rows of other recipes/seeds from the raw file")
    parser.add_argument("--render-only", action="store_true", help="re-render defaults.md from the raw file")
    add_root_argument(parser)
    args = parser.parse_args()
    logging.basicConfig(level=logging.INFO, format="%(asctime)s %(message)s")
    root = results_root(args.root)
    raw_path = root / RAW.name
    cells = Cells("defaults", root)
    rows = json.loads(raw_path.read_text()) if (args.reuse or args.render_only) and raw_path.exists() else []
    if not args.render_only:
        todo = [(r, s) for r in args.recipes for s in args.seeds]
        rows = [row for row in rows if (row["recipe"], row["seed"]) not in todo]
        for recipe, seed in todo:
            row = cells.run(
                cell_name(recipe, seed),
                lambda _, recipe=recipe, seed=seed: run_one(recipe, seed, cells),
                key={"recipe": recipe, "seed": seed},
            )
            rows.append(row)
            write_result(raw_path.name, json.dumps(rows, indent=1) + "\n", root)  # after every cell
    write_result("defaults.md", render(rows), root)
    logging.info("wrote %s and %s", raw_path, root / "defaults.md")


if __name__ == "__main__":
    main()
