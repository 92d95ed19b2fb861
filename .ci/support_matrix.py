"""The support matrix in CHANGELOG.md states what CI tests: compare its "tested by CI" column with this env.

    python .ci/support_matrix.py          # exit 1 naming each package whose installed version differs

Run by ``.ci/run`` in the venv it has just built, so the stated versions stay the ones CI ran. When a fresh CI
venv resolves a newer release, update the table (and the "allowed" column if pyproject.toml changed).
"""

from __future__ import annotations

import importlib.metadata
import platform
import re
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
TABLE = re.compile(r"<!-- support-matrix -->\n(.*?)<!-- /support-matrix -->", re.S)


def stated(text: str) -> dict[str, tuple[str, str]]:
    """``{package: (tested version, allowed range)}`` from the CHANGELOG table (the tested cell's first word)."""
    match = TABLE.search(text)
    if match is None:
        raise ValueError("CHANGELOG.md: no <!-- support-matrix --> table")
    rows = {}
    for line in match.group(1).splitlines()[2:]:
        cells = [c.strip() for c in line.strip().strip("|").split("|")]
        if len(cells) == 3:
            rows[cells[0]] = (cells[1].split()[0], cells[2])
    return rows


def installed(package: str) -> str:
    if package == "Python":
        return platform.python_version()
    return importlib.metadata.version(package).split("+")[0]


def main(changelog: str | None = None) -> int:
    rows = stated((ROOT / "CHANGELOG.md").read_text() if changelog is None else changelog)
    bad = [f"{p}: CHANGELOG says {v}, installed {installed(p)}" for p, (v, _) in rows.items() if installed(p) != v]
    for line in bad:
        sys.stderr.write(f"support matrix: {line}\n")
    if bad:
        sys.stderr.write("Update the 'tested by CI' column of CHANGELOG.md's support matrix to what CI installed.\n")
        return 1
    sys.stdout.write("support matrix: " + ", ".join(f"{p} {v}" for p, (v, _) in rows.items()) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
