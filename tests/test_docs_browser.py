"""The built documentation renders in a real browser: headless Chromium opens the index page and an API page, takes
a screenshot of each and dumps the DOM it laid out; the pages must show their navigation and their content.

Needs the built site (``python -m sphinx -W -b html docs docs/_build/html``, as ``.ci/run`` does; another directory
with ``TORCHRL_IRL_DOCS_HTML``) and Debian's ``chromium``; skipped, with the reason, without either. The
screenshots are kept under ``<site>/_screenshots/`` for a person to look at.
"""

from __future__ import annotations

import os
import shutil
import struct
import subprocess
import zlib
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
SITE = Path(os.environ.get("TORCHRL_IRL_DOCS_HTML", ROOT / "docs" / "_build" / "html"))
CHROMIUM = next((shutil.which(name) for name in ("chromium", "chromium-browser") if shutil.which(name)), None)
API_PAGE = "api/generated/torchrl_irl.rewards.LearnedReward.html"

pytestmark = [
    pytest.mark.skipif(CHROMIUM is None, reason="no chromium on PATH (Debian: apt-get install chromium)"),
    pytest.mark.skipif(
        not (SITE / "index.html").exists(),
        reason=f"no built site at {SITE} (python -m sphinx -W -b html docs docs/_build/html)",
    ),
]


def _chromium(*args: str, profile: Path) -> subprocess.CompletedProcess:
    command = [
        CHROMIUM,
        "--headless",
        "--no-sandbox",  # CI runs as root in a container
        "--disable-gpu",
        "--no-first-run",
        "--disable-extensions",
        "--disable-background-networking",
        f"--user-data-dir={profile}",
        "--window-size=1280,900",
        *args,
    ]
    return subprocess.run(command, capture_output=True, text=True, timeout=120, check=False)


def _png_colours(path: Path) -> int:
    """Number of distinct pixel values of an 8-bit RGB(A) PNG (no imaging library needed)."""
    data = path.read_bytes()
    assert data[:8] == b"\x89PNG\r\n\x1a\n", f"{path} is not a PNG"
    pos, idat, width, height, channels = 8, b"", 0, 0, 0
    while pos < len(data):
        (length,) = struct.unpack(">I", data[pos : pos + 4])
        kind, body = data[pos + 4 : pos + 8], data[pos + 8 : pos + 8 + length]
        if kind == b"IHDR":
            width, height, depth, colour = struct.unpack(">IIBB", body[:10])
            assert depth == 8 and colour in (2, 6), f"{path}: unexpected PNG format (depth {depth}, colour {colour})"
            channels = 3 if colour == 2 else 4
        elif kind == b"IDAT":
            idat += body
        pos += 12 + length
    raw = zlib.decompress(idat)
    stride = width * channels + 1
    colours: set[bytes] = set()
    for row in range(0, height, 4):  # every fourth row is plenty to tell a page from a blank
        line = raw[row * stride + 1 : (row + 1) * stride]  # filtered bytes: distinct enough for this count
        colours.update(line[i : i + channels] for i in range(0, len(line), channels * 8))
    return len(colours)


@pytest.mark.parametrize(
    "page,content",
    [
        ("index.html", ["Getting started", "How-to guides", "Algorithms", "API reference"]),
        (API_PAGE, ["LearnedReward", "from_run", "Transform"]),
    ],
    ids=["index", "api"],
)
def test_page_renders_navigation_and_content(page, content, tmp_path):
    url = (SITE / page).resolve().as_uri()
    assert (SITE / page).exists(), f"{page} missing from the built site"
    shots = SITE / "_screenshots"
    shots.mkdir(exist_ok=True)
    shot = shots / (Path(page).stem + ".png")
    shot.unlink(missing_ok=True)
    result = _chromium(f"--screenshot={shot}", url, profile=tmp_path / "profile-shot")
    assert shot.exists(), f"chromium wrote no screenshot of {page}: {result.stderr[-2000:]}"
    assert shot.stat().st_size > 20_000 and _png_colours(shot) > 50, f"{shot} looks blank"

    dom = _chromium("--dump-dom", url, profile=tmp_path / "profile-dom").stdout
    assert 'class="sidebar-tree"' in dom, f"{page}: no navigation sidebar in the rendered DOM"
    assert dom.count('<a class="reference internal"') >= 20, f"{page}: too few navigation links"
    assert "<article" in dom and 'role="main"' in dom, f"{page}: no main content"
    for text in content:
        assert text in dom, f"{page}: {text!r} not rendered"
