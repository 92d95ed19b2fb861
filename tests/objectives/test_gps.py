"""GPSPolicyLoss: the loss contract, the augmented Lagrangian's minimiser, and its errors."""

from __future__ import annotations

import pytest
import torch
from _loss_contract import LossContract
from tensordict import TensorDict
from tensordict.nn import TensorDictModule
from torch import nn

from torchrl_irl.objectives.gps import GPSPolicyLoss

OBS, ACT, N = 3, 2, 32


def _actor(in_key="observation", out_key="action", seed=0):
    torch.manual_seed(seed)
    net = nn.Sequential(nn.Linear(OBS, 16), nn.Tanh(), nn.Linear(16, ACT))
    return TensorDictModule(net, in_keys=[in_key], out_keys=[out_key])


def _input(seed=1):
    g = torch.Generator().manual_seed(seed)
    return TensorDict(
        {
            "observation": torch.randn(N, OBS, generator=g),
            "action": 2 * torch.randn(N, ACT, generator=g),
            "lagrange_multiplier": 0.1 * torch.randn(N, ACT, generator=g),
            ("next", "reward"): torch.randn(N, 1, generator=g),
        },
        [N],
    )


class TestGPSPolicyLoss(LossContract):
    optimisation_lr = 1e-2

    def make_loss(self, **kwargs):
        return GPSPolicyLoss(_actor(), rho=2.0, **kwargs)

    def make_input(self):
        return _input()

    def renamed_case(self):
        loss = GPSPolicyLoss(_actor(in_key=("obs", "x")), rho=2.0)
        loss.set_keys(action=("ilqr", "u"), lagrange_multiplier="lam")
        td = _input()
        td.rename_key_("observation", ("obs", "x"))
        td.rename_key_("action", ("ilqr", "u"))
        td.rename_key_("lagrange_multiplier", "lam")
        return loss, td

    def expected_none_shape(self, key, td):
        return torch.Size([N])


def test_value_is_the_augmented_lagrangian_and_its_minimiser_is_u_minus_lambda_over_rho():
    td = _input()
    actor = _actor()
    loss = GPSPolicyLoss(actor, rho=4.0, reduction="none")
    out = loss(td)
    pred = actor(td.select("observation").clone())["action"]
    r = pred - td["action"]
    expected = (td["lagrange_multiplier"] * r).sum(-1) + 2.0 * r.pow(2).sum(-1)
    torch.testing.assert_close(out["loss_gps"], expected)
    torch.testing.assert_close(out["constraint_violation_max"], r.norm(dim=-1).max().detach())
    # a free output per sample (one parameter per row) converges to u - λ/ρ
    free = nn.Parameter(torch.zeros(N, ACT))
    per_row = TensorDictModule(lambda idx: free[idx.long().squeeze(-1)], in_keys=["row"], out_keys=["action"])
    td2 = td.clone().set("row", torch.arange(N)[:, None].float())
    loss2 = GPSPolicyLoss(per_row, rho=4.0)
    assert len(list(loss2.parameters())) == 0  # a lambda module has no registered parameters; optimise `free`
    optim = torch.optim.Adam([free], lr=0.1)
    for _ in range(500):
        optim.zero_grad()
        loss2(td2)["loss_gps"].backward()
        optim.step()
    torch.testing.assert_close(free.detach(), td["action"] - td["lagrange_multiplier"] / 4.0, atol=1e-3, rtol=0)


def test_errors():
    with pytest.raises(ValueError, match="rho: expected a positive penalty weight"):
        GPSPolicyLoss(_actor(), rho=0.0)
    loss = GPSPolicyLoss(_actor())
    with pytest.raises(KeyError, match="lagrange_multiplier key"):
        loss(_input().exclude("lagrange_multiplier"))
    bad = _input().set("lagrange_multiplier", torch.zeros(N, 1))
    with pytest.raises(ValueError, match=r"lagrange_multiplier has shape \(32, 1\), expected the action's \(32, 2\)"):
        loss(bad)
