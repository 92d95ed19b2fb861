"""Which recipe runs on which env family: each recipe's tiny command (``.ci/core_smoke.py``) with only ``env=``
changed, started as a user starts it, on a discrete gymnasium env, a terminating MuJoCo env, a dm-control env and a
continuous never-terminating gymnasium env. Each cell is one of: *runs* (exit 0 and a summary.json; wall time),
*refused in the pre-check* (exit 2 before torch is imported; the CPU seconds it took and its one line, which names
the alternative), *refused late* (a one-line error after torch loaded) or *fails* (anything else).

    python benchmarks/env_families.py                              # every recipe x the four families
    python benchmarks/env_families.py --recipes sqil --jobs 2      # re-measure some rows (the rest is kept)

Writes ``benchmarks/results/env_families.md`` (the table in docs/howto/own-env.md) and ``env_families_raw.json``;
``tests/recipes/test_families.py`` checks that the table's refusals are the pre-check's today.
"""

from __future__ import annotations

import argparse
import importlib.util
import json
import os
import re
import subprocess
import sys
import tempfile
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

from _common import RESULTS, ROOT, stamp, write_result

FAMILIES = {
    "CartPole-v1": "discrete actions (gymnasium)",
    "InvertedPendulum-v5": "terminating MuJoCo",
    "dm_control/cheetah-run": "dm-control",
    "Pendulum-v1": "continuous, never terminates",
}
RAW = RESULTS / "env_families_raw.json"
TIMEOUT_S = 900
REFUSED = "refused in the pre-check"

# The recipe file run as __main__; on exit it says whether torch had been imported (a pre-check refusal has not)
# and the CPU seconds the process had used (the machine's load left out).
_WRAPPER = """
import runpy, sys, time
script = sys.argv[1]
sys.argv = [script, *sys.argv[2:]]
try:
    runpy.run_path(script, run_name="__main__")
except SystemExit as e:
    sys.stderr.write(f"\\n@@torch_loaded={'torch' in sys.modules} @@cpu_s={time.process_time():.2f}\\n")
    raise
"""


def _smoke() -> dict[str, list[str]]:
    spec = importlib.util.spec_from_file_location("core_smoke", ROOT / ".ci" / "core_smoke.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module.SMOKE


def _slug(env: str) -> str:
    return env.replace("/", "_")


def tiny_args(recipe: str, env: str, smoke: dict[str, list[str]], runs: Path) -> list[str]:
    """The recipe's CI smoke command with ``env=`` changed; GCL's batches hold whole 1000-step episodes there, DAgger
    steps one env, GCL-iLQR plans 100 steps on InvertedPendulum (its own example)."""
    args = [a for a in smoke[recipe] if not a.startswith("env=")]
    args = [
        a.replace("{tmp}/airl/airl_Pendulum-v1_seed0", str(runs / "airl" / f"airl_{_slug(env)}_seed0")) for a in args
    ]
    if recipe == "dagger":  # its smoke steps 4 point-mass envs side by side; a gymnasium or dm-control env takes 1
        args = [a for a in args if not a.startswith("num_envs=")]
    if recipe == "gcl_ilqr" and env == "InvertedPendulum-v5":  # its own example's horizon (iLQR over 1000 steps: slow)
        args.append("horizon=100")
    if recipe == "gcl" and env in ("InvertedPendulum-v5", "dm_control/cheetah-run"):
        keep = ("frames_per_batch", "total_frames", "eval_interval", "checkpoint_", "heldout", "random_episodes")
        args = [a for a in args if not a.startswith(keep)]
        args += ["frames_per_batch=2000", "total_frames=2000", "eval_interval=2000", "checkpoint_interval=2000"]
        args += ["heldout_demos=0", "random_episodes=1"]
    return [f"env={env}", *args, "num_threads=1", f"log_dir={runs / recipe}"]


def run_cell(recipe: str, env: str, smoke: dict[str, list[str]], runs: Path) -> dict:
    cmd = [sys.executable, "-c", _WRAPPER, str(ROOT / "recipes" / recipe / "train.py")]
    cmd += tiny_args(recipe, env, smoke, runs)
    t0 = time.perf_counter()
    proc = subprocess.Popen(cmd, cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    timed_out = False
    try:
        out, err = proc.communicate(timeout=TIMEOUT_S)
    except subprocess.TimeoutExpired:
        proc.kill()
        out, err = proc.communicate()
        timed_out = True
    wall = time.perf_counter() - t0
    lines = [x for x in (out + err).splitlines() if x.strip() and not x.startswith("@@")]
    errors = [x for x in lines if x.startswith("error: ")]
    done = any((runs / recipe).glob(f"*{_slug(env)}*/summary.json"))
    if proc.returncode == 0 and done:
        outcome = "runs"
    elif proc.returncode == 2 and errors:
        outcome = "refused late" if "@@torch_loaded=True" in err else REFUSED
    elif timed_out and not errors:
        outcome = f"no error in {TIMEOUT_S} s (stopped there)"
    else:
        outcome = "fails"
    line = errors[-1][len("error: ") :] if errors else (lines[-1] if lines else "")
    cpu = re.search(r"@@cpu_s=([\d.]+)", err)
    return {"recipe": recipe, "env": env, "outcome": outcome, "returncode": proc.returncode, "wall_s": round(wall, 1),
            "cpu_s": float(cpu.group(1)) if cpu else None,
            "line": line if outcome != "runs" else "", "command": " ".join(["python", f"recipes/{recipe}/train.py",
            *cmd[4:]])}  # fmt: skip


def _cell(c: dict) -> str:
    if c["outcome"] == "runs":
        return f"runs ({c['wall_s']:.0f} s)"
    if c["outcome"] == REFUSED:
        return f"refused in the pre-check ({c['cpu_s']:.1f} CPU s)" if c.get("cpu_s") is not None else REFUSED
    return f"**{c['outcome']}**"


def render(cells: dict[str, dict], header: str) -> str:
    recipes = sorted(p.parent.name for p in ROOT.glob("recipes/*/train.py"))
    envs = list(FAMILIES)
    rows = ["| recipe | " + " | ".join(f"`{e}` ({FAMILIES[e]})" for e in envs) + " |", "|---" * (len(envs) + 1) + "|"]
    notes = []
    for r in recipes:
        row = []
        for e in envs:
            c = cells.get(f"{r}|{e}")
            row.append("not measured" if c is None else _cell(c))
            if c is not None and c["outcome"] != "runs" and not c["outcome"].startswith("no error"):
                notes.append(f"- `{r}` on `{e}`: {c['line']}")
        rows.append(f"| `{r}` | " + " | ".join(row) + " |")
    text = [
        "Each cell: the recipe's tiny command (`.ci/core_smoke.py`) with only `env=` changed (DAgger on one env, "
        "GCL's batches of whole 1000-step episodes, GCL-iLQR's `horizon=100` on InvertedPendulum), started as "
        "`python recipes/<recipe>/train.py`; *runs*: exit 0 with a summary.json (wall time of the whole tiny run); "
        "*refused in the pre-check*: one line and exit 2 before torch is imported (the CPU seconds of the whole "
        "command, Python's start included).",
        "",
        *rows,
        "",
        f"*no error in {TIMEOUT_S} s*: the tiny run was still going, past the pre-check and its setup, when the "
        "benchmark stopped it (the machine's load average is in the last line).",
        "",
        "What each refusal says (the one line a user sees):",
        "",
        *notes,
        "",
        header,
    ]
    return "\n".join(text) + "\n"


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--recipes", nargs="+", default=sorted(p.parent.name for p in ROOT.glob("recipes/*/train.py")))
    parser.add_argument("--envs", nargs="+", default=list(FAMILIES), choices=list(FAMILIES))
    parser.add_argument("--jobs", type=int, default=1, help="cells run side by side")
    parser.add_argument("--render-only", action="store_true", help="re-render the table from the raw file")
    parser.add_argument("--refused-only", action="store_true", help="re-measure the cells refused in the pre-check")
    args = parser.parse_args()
    smoke = _smoke()
    cells = json.loads(RAW.read_text())["cells"] if RAW.exists() else {}
    if args.render_only:
        write_result("env_families.md", render(cells, json.loads(RAW.read_text())["header"]))
        return 0
    # reward_transfer's source is an AIRL run on the same env: those cells run first
    first = [("airl", e) for e in args.envs] if "reward_transfer" in args.recipes else []
    rest = [(r, e) for r in args.recipes for e in args.envs if (r, e) not in first]
    if args.refused_only:
        first, rest = [], [(r, e) for r, e in rest if cells.get(f"{r}|{e}", {}).get("outcome") == REFUSED]
    with tempfile.TemporaryDirectory() as tmp, ThreadPoolExecutor(args.jobs) as pool:
        for todo in (first, rest):
            for c in pool.map(lambda pair: run_cell(*pair, smoke, Path(tmp)), todo):
                cells[f"{c['recipe']}|{c['env']}"] = c
                shown = f"{c['recipe']:16s} {c['env']:24s} {c['outcome']} ({c['wall_s']} s) {c['line'][:120]}"
                print(shown, flush=True)  # noqa: T201
                _write(cells)  # after each cell: a stopped run keeps what it measured
    return 0


def _write(cells: dict[str, dict]) -> None:
    header = f"Rendered by `python benchmarks/env_families.py` at {stamp()}; load average {os.getloadavg()[0]:.1f}."
    write_result(RAW.name, json.dumps({"header": header, "cells": dict(sorted(cells.items()))}, indent=1) + "\n")
    write_result("env_families.md", render(cells, header))


if __name__ == "__main__":
    sys.exit(main())
