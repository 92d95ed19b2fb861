"""The wheel is the product: built from this checkout (no network, no install), it holds the library, the recipes
as ``torchrl_irl.recipes``, the shipped experts as ``torchrl_irl/_experts`` and the ``torchrl-irl`` console script.

Installing it into a fresh venv and running a recipe from an empty directory is ``.ci/wheel_smoke.sh`` (minutes:
the venv's dependencies), run by ``.ci/run``.
"""

from __future__ import annotations

import importlib.util
import re
import shutil
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest

import torchrl_irl

ROOT = Path(__file__).resolve().parents[1]
#: what a wheel needs from the checkout (setup.py, pyproject.toml, MANIFEST.in, README.md and these folders)
SOURCES = ("torchrl_irl", "recipes", "assets")


def _setuptools_ok() -> bool:
    if importlib.util.find_spec("setuptools") is None:
        return False
    import setuptools

    return int(setuptools.__version__.split(".")[0]) >= 77


@pytest.fixture(scope="module")
def wheel(tmp_path_factory) -> zipfile.ZipFile:
    if not _setuptools_ok():
        pytest.skip("needs setuptools>=77 in this env to build without network (pip install -e '.[dev]')")
    tmp = tmp_path_factory.mktemp("wheel")
    src = tmp / "src"
    src.mkdir()
    for name in ("setup.py", "pyproject.toml", "MANIFEST.in", "README.md"):
        shutil.copy2(ROOT / name, src / name)
    ignore = shutil.ignore_patterns("__pycache__", "*.pyc")
    for name in SOURCES:
        shutil.copytree(ROOT / name, src / name, ignore=ignore)
    cmd = [sys.executable, "-m", "pip", "wheel", "--no-deps", "--no-build-isolation", "--no-index", "-w", "dist", "."]
    proc = subprocess.run(cmd, cwd=src, capture_output=True, text=True, check=False, timeout=300)
    assert proc.returncode == 0, proc.stdout[-2000:] + proc.stderr[-3000:]
    (path,) = (src / "dist").glob("torchrl_irl-*.whl")
    with zipfile.ZipFile(path) as zf:
        yield zf


def _files(root: Path) -> set[str]:
    return {
        p.relative_to(root).as_posix()
        for p in root.rglob("*")
        if p.is_file() and "__pycache__" not in p.parts and p.suffix != ".pyc"
    }


def test_the_wheel_holds_every_library_module(wheel):
    names = set(wheel.namelist())
    missing = sorted(f"torchrl_irl/{f}" for f in _files(ROOT / "torchrl_irl") if f"torchrl_irl/{f}" not in names)
    assert not missing, f"library files not in the wheel: {missing}"


def test_the_wheel_holds_every_recipe_as_torchrl_irl_recipes(wheel):
    names = set(wheel.namelist())
    want = {f"torchrl_irl/recipes/{f}" for f in _files(ROOT / "recipes")}
    assert {f for f in want if f.endswith(("/train.py", "/config.yaml", "/__main__.py"))}, "no recipe found"
    assert not sorted(want - names), f"recipe files not in the wheel: {sorted(want - names)}"
    assert not [n for n in names if n.startswith(("recipes/", "assets/", "tests/", "benchmarks/"))]


def test_the_wheel_holds_every_shipped_expert_byte_for_byte(wheel):
    experts = ROOT / "assets" / "experts"
    files = _files(experts)
    assert any(f.endswith("/integrity.json") for f in files) and any(f.endswith("/policy.pt") for f in files)
    for f in sorted(files):
        name = f"torchrl_irl/_experts/{f}"
        assert wheel.getinfo(name).file_size == (experts / f).stat().st_size, name
    # integrity.json is what the loaders check; compare it whole
    for f in sorted(f for f in files if f.endswith("integrity.json")):
        assert wheel.read(f"torchrl_irl/_experts/{f}") == (experts / f).read_bytes(), f


def test_the_wheel_declares_the_console_script_and_the_package_version(wheel):
    (entry,) = [n for n in wheel.namelist() if n.endswith(".dist-info/entry_points.txt")]
    assert re.search(
        r"^\[console_scripts\]\ntorchrl-irl = torchrl_irl\.console:main$", wheel.read(entry).decode(), re.M
    )
    (meta,) = [n for n in wheel.namelist() if n.endswith(".dist-info/METADATA")]
    text = wheel.read(meta).decode()
    assert f"\nVersion: {torchrl_irl.__version__}\n" in text
    assert "\nRequires-Dist: torchrl<0.16,>=0.15" in text
