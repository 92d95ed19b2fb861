"""README's numbers come from benchmarks/: every results block is the rendered file, stamped with its commit, and
the "default command gives" table was measured with the configs the recipes have now."""

from __future__ import annotations

import importlib.util
import json
import re
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
RESULTS = ROOT / "benchmarks" / "results"
README = (ROOT / "README.md").read_text()
BLOCKS = re.findall(r"<!-- results:([\w.-]+) -->\n(.*?)\n<!-- /results:\1 -->", README, flags=re.S)


def _benchmark_module(name: str):
    sys.path.insert(0, str(ROOT / "benchmarks"))
    try:
        spec = importlib.util.spec_from_file_location(f"benchmarks_{name}", ROOT / "benchmarks" / f"{name}.py")
        module = importlib.util.module_from_spec(spec)
        spec.loader.exec_module(module)
        return module
    finally:
        sys.path.remove(str(ROOT / "benchmarks"))


def test_readme_has_results_blocks():
    assert len(BLOCKS) >= 10, [name for name, _ in BLOCKS]


@pytest.mark.parametrize("name", [name for name, _ in BLOCKS])
def test_readme_results_block_is_the_rendered_file(name):
    body = dict(BLOCKS)[name]
    src = RESULTS / f"{name}.md"
    assert src.exists(), f"README block {name!r} has no benchmarks/results/{name}.md behind it"
    rendered = _benchmark_module("update_readme").render_block(src.read_text())
    assert body.strip() == rendered.strip(), (
        f"README's {name!r} block differs from benchmarks/results/{name}.md: run python benchmarks/update_readme.py"
    )


@pytest.mark.parametrize("name", [name for name, _ in BLOCKS])
def test_results_name_their_commit_and_machine(name):
    text = (RESULTS / f"{name}.md").read_text()
    assert re.search(r"commit `[0-9a-f]{7}", text), f"{name}.md names no commit (benchmarks/_common.stamp())"
    assert "machine:" in text, f"{name}.md names no machine (benchmarks/_common.stamp())"


def test_default_commands_were_measured_with_todays_configs():
    raw = RESULTS / "defaults_raw.json"
    defaults = _benchmark_module("defaults")
    rows = json.loads(raw.read_text())
    measured = {row["recipe"] for row in rows}
    assert measured == set(defaults.METRICS), f"recipes without a measured default: {set(defaults.METRICS) - measured}"
    for row in rows:
        changed = defaults.config_changes(row["config"], defaults.result_config(row["recipe"]))
        assert not changed, (
            f"recipes/{row['recipe']}/config.yaml changed since its default was measured (seed {row['seed']}, commit "
            f"{row['commit']}): {changed}. Rerun: python benchmarks/defaults.py --recipes {row['recipe']} --reuse"
        )
        # progress=false changes no result (a recipe that gained the key keeps its measured row)
        quiet = " progress=false"
        assert row["command"].replace(quiet, "") == f"python recipes/{row['recipe']}/train.py " + " ".join(
            defaults.default_command(row["recipe"], row["seed"])
        ).replace(quiet, "")
        assert re.fullmatch(r"[0-9a-f]{7,}", row["commit"]), (
            f"{row['recipe']} seed {row['seed']}: dirty or unknown commit"
        )
