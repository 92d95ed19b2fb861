"""ControllerBank: GCL's D_samp over linear-Gaussian controller sets -- exact mixture densities, finite weights."""

from __future__ import annotations

import math

import pytest
import torch
from tensordict import TensorDict

from torchrl_irl.control.lg_controller import LinearGaussianController
from torchrl_irl.objectives.gcl import GCLCostLoss, effective_sample_size, importance_weights, trajectory_cost
from torchrl_irl.rewards.cost import CostNetwork
from torchrl_irl.trainers.gcl import GCLCostUpdate
from torchrl_irl.trainers.gcl_controllers import ControllerBank, controller_set_log_prob

H, N_STATE, M = 8, 2, 1


def _controller(seed: int, C: int = 2, std: float = 0.5) -> LinearGaussianController:
    g = torch.Generator().manual_seed(seed)
    return LinearGaussianController(
        torch.randn(C, H + 1, N_STATE, generator=g, dtype=torch.float64),
        torch.randn(C, H, M, generator=g, dtype=torch.float64),
        0.3 * torch.randn(C, H, M, N_STATE, generator=g, dtype=torch.float64),
        std**2 * torch.eye(M, dtype=torch.float64).expand(C, H, M, M).clone(),
    )


def _trajectories(ctrl: LinearGaussianController, n: int, seed: int, terminate_at: int | None = None) -> TensorDict:
    g = torch.Generator().manual_seed(seed)
    X = torch.randn(n, H, N_STATE, generator=g, dtype=torch.float64)
    cond = torch.arange(n) % ctrl.num_conditions
    U = torch.stack([ctrl.sample(X[:, t], t, cond, g) for t in range(H)], 1)
    mask = torch.ones(n, H, dtype=torch.bool)
    absorbing = torch.zeros(n, H, dtype=torch.bool)
    if terminate_at is not None:
        absorbing[0, terminate_at:] = True
    return TensorDict(
        {
            "state": X.float(),
            "observation": X.float(),
            "action": U.float(),
            "mask": mask,
            "absorbing": absorbing,
        },
        [n, H],
    )


def _manual_set_log_prob(ctrl: LinearGaussianController, traj: TensorDict) -> torch.Tensor:
    """1/C Σ_c Π_t N(u_t; …) by an explicit per-step Normal, over the real steps."""
    real = traj["mask"] & ~traj["absorbing"]
    out = []
    for i in range(traj.shape[0]):
        per_c = []
        for c in range(ctrl.num_conditions):
            lp = torch.zeros((), dtype=torch.float64)
            for t in range(H):
                if not real[i, t]:
                    continue
                x = traj["state"][i, t].double()
                mean = ctrl.U[c, t] + ctrl.K[c, t] @ (x - ctrl.X[c, t])
                lp = (
                    lp
                    + torch.distributions.Normal(mean, ctrl.cov[c, t].diagonal().sqrt())
                    .log_prob(traj["action"][i, t].double())
                    .sum()
                )
            per_c.append(lp)
        out.append(torch.logsumexp(torch.stack(per_c), 0) - math.log(ctrl.num_conditions))
    return torch.stack(out)


def test_controller_set_log_prob_is_the_mixture_over_conditions():
    ctrl = _controller(0)
    traj = _trajectories(ctrl, 5, 1, terminate_at=5)
    assert torch.allclose(controller_set_log_prob(ctrl, traj), _manual_set_log_prob(ctrl, traj), atol=1e-5)


def test_bank_mixture_over_iterations_matches_a_manual_balance_heuristic():
    demos = _trajectories(_controller(9), 3, 2)
    bank = ControllerBank(demos)
    c0, c1 = _controller(0), _controller(1)
    bank.register_controller(c0)
    t0 = _trajectories(c0, 4, 3)
    bank.extend(t0)
    bank.register_controller(c1)
    t1 = _trajectories(c1, 2, 4, terminate_at=6)
    bank.extend(t1, torch.tensor([True, False]))
    assert len(bank) == 6 and bank.counts.tolist() == [4, 2]
    log_q_s, log_q_d = bank.background_log_q(torch.arange(6), num_demos=3)
    every = torch.cat([t0, t1])
    manual = torch.logaddexp(
        math.log(4 / 6) + _manual_set_log_prob(c0, every), math.log(2 / 6) + _manual_set_log_prob(c1, every)
    )
    assert torch.allclose(log_q_s, manual, atol=1e-5)
    manual_d = torch.logaddexp(
        math.log(4 / 6) + _manual_set_log_prob(c0, demos), math.log(2 / 6) + _manual_set_log_prob(c1, demos)
    )
    assert torch.allclose(log_q_d, manual_d, atol=1e-5)
    assert bank.stats()["samples/terminated_fraction"] == pytest.approx(1 / 6)


def test_importance_weights_from_controller_densities_are_finite_and_normalised_in_log_space():
    """Far-off trajectories have log q of order −1e4: the weights stay finite and sum to 1 (logsumexp / softmax)."""
    demos = _trajectories(_controller(9), 3, 2)
    bank = ControllerBank(demos)
    ctrl = _controller(0, std=0.01)  # narrow controllers: huge |log q| on trajectories they did not sample
    bank.register_controller(ctrl)
    bank.extend(_trajectories(ctrl, 6, 5))
    log_q_s, log_q_d = bank.background_log_q(torch.arange(6), num_demos=3)
    assert log_q_d.max() < -1e3  # the demos are far from these controllers
    log_q = torch.cat([log_q_s, log_q_d])
    costs = 50 * torch.randn(9, dtype=torch.float64)
    w = importance_weights(costs, log_q)
    assert torch.isfinite(w).all() and w.sum().item() == pytest.approx(1.0, abs=1e-12)
    log_w = -costs - log_q
    assert torch.logsumexp(torch.log_softmax(log_w, 0), 0).abs().item() < 1e-12
    assert 1.0 <= float(effective_sample_size(log_w)) <= 9.0

    # the loss on a background batch from the bank is finite and differentiable
    cost = CostNetwork(N_STATE, M, hidden_sizes=(8,))
    loss = GCLCostLoss(cost)
    demo = demos.clone()
    demo["log_q"] = log_q_d[:, None].expand(3, H).float()
    samples = bank.trajectories(torch.arange(6))
    samples["log_q"] = log_q_s[:, None].expand(6, H).float()
    out = loss(TensorDict(demo=demo, samples=samples))
    out["loss_ioc"].backward()
    assert torch.isfinite(out["loss_ioc"]) and torch.isfinite(out["ess"])
    assert torch.isfinite(trajectory_cost(cost(samples.clone())["cost"])).all()


def test_bank_refuses_bad_use():
    demos = _trajectories(_controller(9), 3, 2)
    with pytest.raises(KeyError, match="'state'"):
        ControllerBank(demos.exclude("state"))
    bank = ControllerBank(demos)
    with pytest.raises(RuntimeError, match="register_controller"):
        bank.extend(demos)
    with pytest.raises(RuntimeError, match="register_controller"):
        bank.register_policy()
    with pytest.raises(RuntimeError, match="empty"):
        bank.background_log_q(torch.arange(1), num_demos=1)


def test_cost_update_runs_algorithm_2_on_a_controller_bank():
    """GCLCostUpdate without an assembler: the caller grows the bank, cost_steps() takes the K cost steps."""
    demos = _trajectories(_controller(9), 3, 2)
    bank = ControllerBank(demos)
    ctrl = _controller(0)
    bank.register_controller(ctrl)
    bank.extend(_trajectories(ctrl, 6, 5))
    cost = CostNetwork(N_STATE, M, hidden_sizes=(8,))
    loss = GCLCostLoss(cost)
    before = [p.detach().clone() for p in cost.parameters()]
    update = GCLCostUpdate(
        loss,
        torch.optim.Adam(loss.parameters(), lr=1e-2),
        bank,
        None,
        num_updates=3,
        demo_batch_size=2,
        sample_batch_size=4,
        generator=torch.Generator().manual_seed(0),
    )
    metrics = update.cost_steps()
    assert {"cost/loss_ioc", "cost/ess", "samples/num_trajectories"} <= set(metrics)
    assert any(not torch.equal(a, b) for a, b in zip(before, cost.parameters(), strict=True))
    with pytest.raises(RuntimeError, match="without an assembler"):
        update(demos)
