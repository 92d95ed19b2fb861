"""The ``Examples:`` of every library docstring run (they are the code blocks of the API reference pages).

One test per module holding ``>>>`` examples; ``doctest`` with ``ELLIPSIS`` and ``NORMALIZE_WHITESPACE``. The
modules whose examples fail today are listed in ``KNOWN_FAILURES`` with the failure, as strict xfails: the test
starts failing the day the example is fixed, so the entry is removed with the fix.
"""

from __future__ import annotations

import doctest
import importlib
from pathlib import Path

import pytest
import torch

ROOT = Path(__file__).resolve().parents[1]
PACKAGE = ROOT / "torchrl_irl"
MODULES = sorted(
    ".".join(path.relative_to(ROOT).with_suffix("").parts).removesuffix(".__init__")
    for path in PACKAGE.rglob("*.py")
    if ">>>" in path.read_text()
)
KNOWN_FAILURES = {
    "torchrl_irl.control.lg_controller": "LinearGaussianController example: log_prob on float32 trajectories raises "
    "'expected scalar type Float but found Double'",
    "torchrl_irl.trainers.gcl_controllers": "ControllerBank example: register_controller raises the same dtype "
    "error (LinearGaussianController.log_prob), then background_log_q an IndexError",
    "torchrl_irl.config.core": "Schema example: the dataclasses defined in the example are not found when the "
    "annotations are resolved (NameError: name 'Optim' is not defined)",
    "torchrl_irl.objectives.gps": "GPSPolicyLoss example: uses torch, which the module no longer imports at top "
    "level (NameError: name 'torch' is not defined)",
}


def _param(name: str):
    if name in KNOWN_FAILURES:
        return pytest.param(name, marks=pytest.mark.xfail(reason=KNOWN_FAILURES[name], strict=True))
    return name


def test_modules_with_examples_found():
    assert len(MODULES) >= 30, MODULES
    assert set(KNOWN_FAILURES) <= set(MODULES)


@pytest.mark.parametrize("name", [_param(name) for name in MODULES])
def test_docstring_examples_run(name):
    dtype = torch.get_default_dtype()
    torch.manual_seed(0)
    try:
        result = doctest.testmod(
            importlib.import_module(name), optionflags=doctest.ELLIPSIS | doctest.NORMALIZE_WHITESPACE, report=True
        )
    finally:
        torch.set_default_dtype(dtype)
    assert result.attempted > 0, f"{name}: no example ran"
    assert result.failed == 0, f"{name}: {result.failed} of {result.attempted} examples failed (output above)"
