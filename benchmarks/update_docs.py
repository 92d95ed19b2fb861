"""Paste benchmark result files into the documentation pages (``docs/**/*.md``) and README.md, between
``<!-- results:NAME -->`` and ``<!-- /results:NAME -->``.

python benchmarks/update_docs.py          # after running the benchmarks
python benchmarks/update_docs.py --check  # exit 1 naming each block that differs from its file

Each block is ``benchmarks/results/NAME.md`` as it is, its pictures linked relative to the page. README's
``defaults`` block is the compact headline table (``headline``): the same rows and numbers, each linked to its
algorithm's page, without the per-seed column. ``tests/test_benchmark_claims.py`` checks every block against this
rendering, so a number on a page cannot differ from the file the benchmark wrote.
"""

from __future__ import annotations

import argparse
import os
import re
import sys
from pathlib import Path

from _common import RESULTS, ROOT

BLOCK = re.compile(r"<!-- results:([\w.-]+) -->\n(?:(.*?)\n)?<!-- /results:\1 -->", flags=re.S)  # empty: filled too
README = ROOT / "README.md"

# recipe -> its documentation page (README's headline table links each row there)
DOC_PAGE = {
    "gail": "docs/algorithms/gail.md",
    "airl": "docs/algorithms/airl.md",
    "gcl": "docs/algorithms/gcl.md",
    "bc": "docs/algorithms/bc.md",
    "dagger": "docs/algorithms/dagger.md",
    "conditional": "docs/algorithms/conditional.md",
    "maxent": "docs/algorithms/maxent.md",
    "trpo": "docs/algorithms/trpo.md",
    "gps": "docs/algorithms/gps.md",
    "dac": "docs/algorithms/dac.md",
}
NAMES = {
    "gail": "GAIL",
    "airl": "AIRL",
    "gcl": "Guided Cost Learning",
    "bc": "Behavioural cloning",
    "dagger": "DAgger",
    "conditional": "Command-conditioned BC",
    "maxent": "Deep MaxEnt IRL (tabular)",
    "trpo": "TRPO (true reward)",
    "gps": "Guided Policy Search",
    "dac": "DAC (off-policy)",
}


def pages() -> list[Path]:
    """Every page that may hold results blocks: README.md and the documentation's Markdown pages."""
    return [README, *sorted((ROOT / "docs").rglob("*.md"))]


def _relative(target: Path, page: Path) -> str:
    return Path(os.path.relpath(target, page.parent)).as_posix()


def headline(text: str, page: Path) -> str:
    """``defaults.md`` as README's compact table: algorithm (linked to its page), env, measure, mean, wall time."""
    lines = text.strip().splitlines()
    rows, rest = [], []
    for line in lines:
        m = re.match(
            r"\| `python recipes/(\w+)/train\.py` \| (.*?) \| (.*?) \| (.*?) \| (.*?) \| (.*?) \| (.*?) \|$", line
        )
        if m:
            recipe, env, measure, _per_seed, mean, wall, _commit = m.groups()
            link = _relative(ROOT / DOC_PAGE[recipe], page)
            rows.append(f"| [{NAMES[recipe]}]({link}) | {env} | {measure} | {mean} | {wall} |")
        elif line.startswith("Each row:") or "rendered at commit" in line:
            rest.append(line)
    if not rows:
        raise ValueError("benchmarks/results/defaults.md holds no `python recipes/<algo>/train.py` rows")
    head = [
        "| algorithm | env | measure (default command) | mean of seeds 0-2 | wall time per run |",
        "|---|---|---|---|---|",
    ]
    return "\n".join([*head, *rows, "", *rest])


def render_block(name: str, text: str, page: Path = README) -> str:
    """A results file as ``page`` shows it: pictures linked relative to the page; README's defaults: ``headline``."""
    if page == README and name == "defaults":
        return headline(text, page)
    results = _relative(RESULTS, page)
    return re.sub(r"\]\((?!https?://|\.\./|benchmarks/)([\w.-]+\.png)\)", rf"]({results}/\1)", text.strip())


def render_page(page: Path) -> str:
    """The page with every block replaced by its rendered results file (blocks without a file are left alone)."""
    text = page.read_text()

    def replace(match: re.Match) -> str:
        name = match.group(1)
        src = RESULTS / f"{name}.md"
        if not src.exists():
            return match.group(0)
        return f"<!-- results:{name} -->\n{render_block(name, src.read_text(), page)}\n<!-- /results:{name} -->"

    return BLOCK.sub(replace, text)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--check", action="store_true", help="change nothing; exit 1 if a block is out of date")
    args = parser.parse_args(argv)
    stale = []
    for page in pages():
        rendered = render_page(page)
        if rendered != page.read_text():
            stale.append(page.relative_to(ROOT).as_posix())
            if not args.check:
                page.write_text(rendered)
    for name in stale:
        print(f"{name}: {'out of date' if args.check else 'updated'}")
    return 1 if (args.check and stale) else 0


if __name__ == "__main__":
    sys.exit(main())
