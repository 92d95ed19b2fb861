"""Paste benchmark result files into README.md between ``<!-- results:NAME -->`` and ``<!-- /results:NAME -->``.

python benchmarks/update_readme.py     # after running the benchmarks
"""

from __future__ import annotations

import re

from _common import RESULTS, ROOT


def render_block(text: str) -> str:
    """A results file as README shows it: pictures linked from the repository root."""
    return re.sub(r"\]\((?!https?://|benchmarks/)([\w.-]+\.png)\)", r"](benchmarks/results/\1)", text.strip())


def main() -> None:
    readme = ROOT / "README.md"
    text = readme.read_text()
    for match in re.finditer(r"<!-- results:([\w.-]+) -->", text):
        name = match.group(1)
        src = RESULTS / f"{name}.md"
        if not src.exists():
            continue
        body = render_block(src.read_text())
        block = f"<!-- results:{name} -->\n{body}\n<!-- /results:{name} -->"
        pattern = rf"<!-- results:{re.escape(name)} -->.*?<!-- /results:{re.escape(name)} -->"
        text = re.sub(pattern, lambda _m, b=block: b, text, flags=re.S)
    readme.write_text(text)


if __name__ == "__main__":
    main()
