"""The ``torchrl-irl`` command: one entry point for every recipe.

    torchrl-irl --help                      # the recipes, one line each
    torchrl-irl gail --help                 # a recipe's keys, defaults and help
    torchrl-irl gail env=Pendulum-v1 seed=1 # run it (the same as python -m torchrl_irl.recipes.gail ...)

Each recipe is ``recipes/<algo>/train.py`` with its ``config.yaml``: in a source checkout the top-level
``recipes/`` folder, in an installed wheel the package ``torchrl_irl.recipes``. ``torchrl-irl <algo> ...`` runs
that file as a script (``--help`` and bad overrides are answered before torch loads), exactly as
``python recipes/<algo>/train.py ...`` does in a checkout.
"""

from __future__ import annotations

import ast
import difflib
import runpy
import sys
from collections.abc import Sequence
from pathlib import Path

import torchrl_irl.cli as cli
from torchrl_irl.cli import EXIT_USAGE

__all__ = ["available_recipes", "main", "recipe_script", "recipes_dir", "run_recipe", "run_script"]

PROG = "torchrl-irl"
SCRIPT = "train.py"


def recipes_dir() -> Path:
    """The folder holding ``<algo>/train.py``: ``torchrl_irl/recipes`` in an installed wheel, else the source
    checkout's top-level ``recipes/`` (an editable install, or ``torchrl_irl`` on ``PYTHONPATH``)."""
    package = Path(__file__).resolve().parent
    installed = package / "recipes"
    return installed if installed.is_dir() else package.parent / "recipes"


def available_recipes() -> dict[str, str]:
    """``{algo: one-line description}`` for every ``<algo>/train.py`` under :func:`recipes_dir` (sorted); the line
    is the first paragraph of the script's docstring, read without importing it."""
    out = {}
    base = recipes_dir()
    for script in sorted(base.glob(f"*/{SCRIPT}")):
        doc = ast.get_docstring(ast.parse(script.read_text(encoding="utf-8"))) or ""
        out[script.parent.name] = " ".join(doc.strip().split("\n\n")[0].split())
    return out


def recipe_script(name: str) -> Path:
    """The ``train.py`` of recipe ``name``.

    Raises:
        ValueError: no such recipe (the message lists the recipes and the closest name).
    """
    script = recipes_dir() / name / SCRIPT
    if name.startswith((".", "_")) or "/" in name or not script.is_file():
        names = list(available_recipes())
        close = difflib.get_close_matches(name, names, n=1)
        hint = f" Did you mean {close[0]!r}?" if close else ""
        raise ValueError(f"unknown recipe {name!r}: expected one of {', '.join(names)}.{hint} ({PROG} --help)")
    return script


def run_recipe(name: str, argv: Sequence[str] = ()) -> None:
    """Run recipe ``name`` as a script with the overrides ``argv`` (``key=value``, ``--help``, ``--debug``).

    Like ``python recipes/<name>/train.py *argv``: see :func:`run_script`.

    Raises:
        ValueError: no such recipe.
    """
    run_script(recipe_script(name), argv, prog=f"{PROG} {name}")


def run_script(script: str | Path, argv: Sequence[str] = (), *, prog: str | None = None) -> None:
    """Run a recipe's ``train.py`` as ``__main__`` with ``sys.argv`` set to it and ``argv``, as ``python script
    *argv`` would: it exits the way the script does (``SystemExit`` 0 on ``--help``, 2 on a bad override).
    ``prog``: how ``--help`` names the command (default: the recipe's own ``python recipes/<algo>/train.py``)."""
    saved, saved_prog = sys.argv, cli.INVOKED_AS
    sys.argv = [str(script), *argv]
    cli.INVOKED_AS = prog
    try:
        runpy.run_path(str(script), run_name="__main__")
    finally:
        sys.argv, cli.INVOKED_AS = saved, saved_prog


def _usage() -> str:
    recipes = available_recipes()
    width = max((len(n) for n in recipes), default=0)
    lines = [
        f"usage: {PROG} <recipe> [key=value ...] [--help] [--debug]",
        "",
        "Imitation learning and inverse RL recipes on TorchRL. Each recipe's keys, defaults and help:",
        f"{PROG} <recipe> --help. Runs log to TensorBoard under log_dir (default ./runs).",
        "",
        "recipes:",
        *(f"  {name:<{width}}  {desc}" for name, desc in recipes.items()),
        "",
    ]
    return "\n".join(lines)


def main(argv: Sequence[str] | None = None) -> int:
    """``torchrl-irl <recipe> [key=value ...]``; returns the exit status (0 after a run, 2 on a usage error)."""
    argv = list(sys.argv[1:] if argv is None else argv)
    if not argv or argv[0] in ("-h", "--help", "help"):
        (sys.stdout if argv else sys.stderr).write(_usage())
        return 0 if argv else EXIT_USAGE
    try:
        script = recipe_script(argv[0])
    except ValueError as err:
        sys.stderr.write(f"error: {err}\n")
        return EXIT_USAGE
    run_script(script, argv[1:], prog=f"{PROG} {argv[0]}")  # --help, a bad override or a failed run: the recipe's own SystemExit
    return 0


if __name__ == "__main__":
    sys.exit(main())
