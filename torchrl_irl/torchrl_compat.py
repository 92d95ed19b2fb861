"""The one place the library reaches TorchRL's private helpers.

TorchRL keeps some helpers every loss needs behind a leading underscore. Importing them all over the library
would break in many places at once when TorchRL moves them; here each is reached once, checked against the
installed version, with a plain fallback that computes the same thing (``tests/test_torchrl_compat.py`` checks
they agree).

* :func:`reduce_loss` — ``torchrl.objectives.utils._reduce``: ``"none"`` keeps the shape, ``"mean"`` / ``"sum"``
  reduce to a scalar, as every TorchRL ``LossModule`` reduces its ``loss_*`` entries.
"""

from __future__ import annotations

import logging
from collections.abc import Callable

import torch

logger = logging.getLogger(__name__)

__all__ = ["TORCHRL_REDUCE", "reduce_loss", "reduce_loss_fallback"]

REDUCTIONS = ("none", "mean", "sum")


def reduce_loss_fallback(tensor: torch.Tensor, reduction: str) -> torch.Tensor:
    """``none`` / ``mean`` / ``sum`` of a loss tensor (what TorchRL's ``_reduce`` does without mask or weights)."""
    if reduction == "none":
        return tensor
    if reduction == "mean":
        return tensor.mean()
    if reduction == "sum":
        return tensor.sum()
    raise ValueError(f"reduction: expected one of {REDUCTIONS}, got {reduction!r}.")


def _torchrl_reduce() -> Callable[[torch.Tensor, str], torch.Tensor] | None:
    try:
        from torchrl.objectives.utils import _reduce
    except ImportError:  # moved or renamed in another TorchRL version
        logger.info("torchrl.objectives.utils._reduce not found: losses reduce with the library's own none/mean/sum")
        return None
    return _reduce


#: TorchRL's own reduction helper where the installed version has it (else ``None``).
TORCHRL_REDUCE = _torchrl_reduce()


def reduce_loss(tensor: torch.Tensor, reduction: str) -> torch.Tensor:
    """Reduce a per-sample loss as TorchRL's losses do (``"none"``, ``"mean"``, ``"sum"``)."""
    if reduction not in REDUCTIONS:
        raise ValueError(f"reduction: expected one of {REDUCTIONS}, got {reduction!r}.")
    if TORCHRL_REDUCE is None:
        return reduce_loss_fallback(tensor, reduction)
    return TORCHRL_REDUCE(tensor, reduction)
