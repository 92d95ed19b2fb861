"""The support matrix (CHANGELOG.md) is consistent with pyproject.toml: every package it states is a dependency
with the same allowed range, and every tested version lies inside it. ``.ci/support_matrix.py`` checks, in CI, that
the tested versions are the ones installed."""

from __future__ import annotations

import importlib.util
import platform
from pathlib import Path

import pytest

tomllib = pytest.importorskip("tomllib", reason="Python 3.11+ (tomllib) reads pyproject.toml")
pytest.importorskip("packaging", reason="packaging (pip's, setuptools') compares the version ranges")
from packaging.requirements import Requirement  # noqa: E402
from packaging.specifiers import SpecifierSet  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]


def _support_matrix():
    spec = importlib.util.spec_from_file_location("support_matrix", ROOT / ".ci" / "support_matrix.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_the_stated_versions_lie_in_pyprojects_ranges():
    project = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]
    deps = {Requirement(d).name: Requirement(d).specifier for d in project["dependencies"]}
    deps["Python"] = SpecifierSet(project["requires-python"])
    rows = _support_matrix().stated((ROOT / "CHANGELOG.md").read_text())
    assert {"Python", "torch", "torchrl", "tensordict", "gymnasium", "mujoco", "dm-control"} <= set(rows)
    for package, (tested, allowed) in rows.items():
        assert package in deps, f"{package} is in the support matrix but not a dependency in pyproject.toml"
        assert SpecifierSet(allowed) == deps[package], f"{package}: matrix allows {allowed}, pyproject {deps[package]}"
        assert tested in deps[package], f"{package} {tested} is outside pyproject's {deps[package]}"


def test_the_checker_reads_the_table_and_flags_a_mismatch(capsys):
    sm = _support_matrix()
    text = "<!-- support-matrix -->\n| a | b | c |\n|---|---|---|\n| Python | 0.0.1 | >=0 |\n<!-- /support-matrix -->"
    assert sm.stated(text) == {"Python": ("0.0.1", ">=0")}
    assert sm.main(text) == 1
    assert f"Python: CHANGELOG says 0.0.1, installed {platform.python_version()}" in capsys.readouterr().err
    assert sm.main(text.replace("0.0.1", platform.python_version())) == 0
