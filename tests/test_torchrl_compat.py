"""The TorchRL shim: the private helper it reaches computes what its fallback computes."""

from __future__ import annotations

import pytest
import torch

from torchrl_irl.torchrl_compat import TORCHRL_REDUCE, reduce_loss, reduce_loss_fallback


@pytest.mark.parametrize("reduction", ["none", "mean", "sum"])
def test_reduce_loss_matches_the_fallback(reduction):
    x = torch.randn(7, 3, generator=torch.Generator().manual_seed(0))
    torch.testing.assert_close(reduce_loss(x, reduction), reduce_loss_fallback(x, reduction))
    assert (reduce_loss(x, reduction).dim() == 0) == (reduction != "none")


def test_the_installed_torchrl_is_used_and_unknown_reductions_refused():
    assert TORCHRL_REDUCE is not None  # torchrl 0.15 has it; another version falls back (and says so)
    with pytest.raises(ValueError, match="reduction: expected one of"):
        reduce_loss(torch.ones(2), "max")
