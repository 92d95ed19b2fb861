"""The numbers of README and the documentation pages come from benchmarks/: every results block is the rendered
file, stamped with its commit, and the "default command gives" table was measured with the configs the recipes
have now."""

from __future__ import annotations

import importlib.util
import json
import re
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
RESULTS = ROOT / "benchmarks" / "results"
PAGES = [ROOT / "README.md", *sorted((ROOT / "docs").rglob("*.md"))]
BLOCK = re.compile(r"<!-- results:([\w.-]+) -->\n(?:(.*?)\n)?<!-- /results:\1 -->", flags=re.S)  # empty: filled too
BLOCKS = [(page, name, body) for page in PAGES for name, body in BLOCK.findall(page.read_text())]
NAMES = sorted({name for _, name, _ in BLOCKS})


def _benchmark_module(name: str):
    sys.path.insert(0, str(ROOT / "benchmarks"))
    try:
        spec = importlib.util.spec_from_file_location(f"benchmarks_{name}", ROOT / "benchmarks" / f"{name}.py")
        module = importlib.util.module_from_spec(spec)
        spec.loader.exec_module(module)
        return module
    finally:
        sys.path.remove(str(ROOT / "benchmarks"))


def _where(page: Path) -> str:
    return page.relative_to(ROOT).as_posix()


def test_pages_have_results_blocks():
    assert len(NAMES) >= 30, NAMES
    readme = [name for page, name, _ in BLOCKS if page == ROOT / "README.md"]
    assert readme == ["defaults"], f"README's one results block is the headline table, not {readme}"


@pytest.mark.parametrize("page,name,body", BLOCKS, ids=[f"{_where(p)}:{n}" for p, n, _ in BLOCKS])
def test_results_block_is_the_rendered_file(page, name, body):
    src = RESULTS / f"{name}.md"
    assert src.exists(), f"{_where(page)}: block {name!r} has no benchmarks/results/{name}.md behind it"
    rendered = _benchmark_module("update_docs").render_block(name, src.read_text(), page)
    assert body.strip() == rendered.strip(), (
        f"{_where(page)}'s {name!r} block differs from benchmarks/results/{name}.md: run python benchmarks/update_docs.py"
    )


def test_headline_table_keeps_the_numbers_of_its_file():
    """README's compact table drops columns, never changes a number: each row's mean and wall time are the file's."""
    src = (RESULTS / "defaults.md").read_text()
    readme = dict((n, b) for p, n, b in BLOCKS if p == ROOT / "README.md")["defaults"]
    rows = re.findall(
        r"^\| `python recipes/(\w+)/train\.py` \| (.*?) \| .*? \| .*? \| (.*?) \| (.*?) \|", src, flags=re.M
    )
    assert len(rows) >= 10
    for recipe, env, mean, wall in rows:
        assert re.search(
            rf"\]\(docs/algorithms/\w[\w-]*\.md\) \| {re.escape(env)} \| .*? \| {re.escape(mean)} \| {re.escape(wall)} \|",
            readme,
        ), recipe


@pytest.mark.parametrize("name", NAMES)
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
