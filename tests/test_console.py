"""The ``torchrl-irl`` command: it lists every recipe, answers a recipe's ``--help`` and bad input before torch
loads, and runs a recipe exactly as ``python recipes/<algo>/train.py`` does."""

from __future__ import annotations

import importlib.util
import os
import subprocess
import sys
from pathlib import Path

import pytest

from torchrl_irl import console

ROOT = Path(__file__).resolve().parents[1]
RECIPES = sorted(p.parent.name for p in (ROOT / "recipes").glob("*/train.py"))


def _run(*args: str, cwd: Path) -> subprocess.CompletedProcess:
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    cmd = [sys.executable, "-m", "torchrl_irl.console", *args]
    return subprocess.run(cmd, cwd=cwd, env=env, capture_output=True, text=True, check=False, timeout=120)


def test_every_recipe_is_listed_with_its_one_line_description():
    recipes = console.available_recipes()
    assert list(recipes) == RECIPES and len(RECIPES) >= 10
    assert recipes["gail"].startswith("GAIL (Ho & Ermon 2016") and all(recipes.values())
    assert all("\n" not in d for d in recipes.values())


def test_every_recipe_is_a_package_with_a_main():
    """setup.py ships recipes/<algo>/ as torchrl_irl.recipes.<algo> only with an __init__.py; __main__.py makes
    ``python -m torchrl_irl.recipes.<algo>`` run train.py."""
    assert (ROOT / "recipes" / "__init__.py").is_file()
    for name in RECIPES:
        assert (ROOT / "recipes" / name / "__init__.py").is_file(), name
        main = (ROOT / "recipes" / name / "__main__.py").read_text()
        assert 'run_script(Path(__file__).with_name("train.py"), sys.argv[1:])' in main, name


def test_help_lists_the_recipes_and_a_recipe_answers_its_own_help(tmp_path):
    out = _run("--help", cwd=tmp_path)
    assert out.returncode == 0, out.stderr
    for name in RECIPES:
        assert f"\n  {name} " in out.stdout
    gail = _run("gail", "--help", cwd=tmp_path)
    assert gail.returncode == 0, gail.stderr
    assert "discriminator_batch_size" in gail.stdout and "default Pendulum-v1" in gail.stdout
    assert not any(tmp_path.iterdir())  # --help writes nothing


def test_no_recipe_an_unknown_one_and_a_bad_override_exit_2_in_one_line(tmp_path):
    bare = _run(cwd=tmp_path)
    assert bare.returncode == 2 and "usage: torchrl-irl <recipe>" in bare.stderr
    typo = _run("gial", cwd=tmp_path)
    assert typo.returncode == 2
    assert typo.stderr.strip() == (
        f"error: unknown recipe 'gial': expected one of {', '.join(RECIPES)}. Did you mean 'gail'? (torchrl-irl --help)"
    )
    bad = _run("bc", "num_steps=abc", cwd=tmp_path)
    assert bad.returncode == 2 and "num_steps" in bad.stderr and "Traceback" not in bad.stderr


@pytest.mark.parametrize("name", ["../gail", "_x", "gail/train.py"])
def test_a_recipe_name_is_not_a_path(name):
    with pytest.raises(ValueError, match="unknown recipe"):
        console.recipe_script(name)


def test_a_tiny_run_from_another_directory(tmp_path):
    """maxent (tabular, no torch env) for a couple of iterations: the console runs the recipe to its summary."""
    args = ["maxent", "grid_size=6", "horizon=8", "num_demos=4", "num_iterations=2", "eval_interval=2"]
    out = _run(*args, "progress=false", "log_dir=runs", cwd=tmp_path)
    assert out.returncode == 0, out.stderr[-3000:]
    assert list((tmp_path / "runs").rglob("summary.json"))


def test_python_m_runs_a_recipe_in_an_editable_install(tmp_path):
    """``pip install -e .`` maps ``torchrl_irl.recipes`` to the checkout's ``recipes/`` (setup.py's package_dir):
    ``python -m torchrl_irl.recipes.<algo>`` then works from any directory (the wheel: .ci/wheel_smoke.sh)."""
    spec = importlib.util.find_spec("torchrl_irl.recipes")
    where = Path(next(iter(spec.submodule_search_locations))).resolve() if spec is not None else None
    if where != ROOT / "recipes":
        pytest.skip(f"torchrl_irl.recipes is {where}, not this checkout's recipes/ (pip install -e . here)")
    env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}
    cmd = [sys.executable, "-m", "torchrl_irl.recipes.bc", "--help"]
    out = subprocess.run(cmd, cwd=tmp_path, env=env, capture_output=True, text=True, check=False, timeout=120)
    assert out.returncode == 0 and "num_steps" in out.stdout, out.stderr
