"""Linear-Gaussian controllers of GCL's iLQR sampler: exact log-densities, the MaxEnt-LQR covariance, convexity."""

from __future__ import annotations

import math

import pytest
import torch
from torch.distributions import MultivariateNormal

from torchrl_irl.control import ILQR, QuadraticCost, TorchDynamics
from torchrl_irl.control.lg_controller import (
    ConvexifiedILQR,
    LinearGaussianController,
    convexify_expansion,
    maxent_controller,
)


def _random_controller(C=2, T=6, n=3, m=2, wrap=(), seed=0) -> LinearGaussianController:
    g = torch.Generator().manual_seed(seed)
    A = torch.randn(C, T, m, m, generator=g, dtype=torch.float64)
    cov = A @ A.transpose(-1, -2) + 0.1 * torch.eye(m, dtype=torch.float64)
    return LinearGaussianController(
        torch.randn(C, T + 1, n, generator=g, dtype=torch.float64),
        torch.randn(C, T, m, generator=g, dtype=torch.float64),
        torch.randn(C, T, m, n, generator=g, dtype=torch.float64),
        cov,
        wrap,
    )


def test_log_prob_equals_a_reference_normal_on_sampled_actions():
    ctrl = _random_controller()
    g = torch.Generator().manual_seed(1)
    N, (C, T, _), n = 5, ctrl.U.shape, ctrl.X.shape[-1]
    cond = torch.tensor([0, 1, 1, 0, 1])
    X = torch.randn(N, T, n, generator=g, dtype=torch.float64)
    U = torch.stack([ctrl.sample(X[:, t], t, cond, g) for t in range(T)], 1)
    got = ctrl.log_prob(X, U)  # (N, C)
    for i in range(N):
        for c in range(C):
            ref = sum(
                MultivariateNormal(ctrl.U[c, t] + ctrl.K[c, t] @ (X[i, t] - ctrl.X[c, t]), ctrl.cov[c, t]).log_prob(
                    U[i, t]
                )
                for t in range(T)
            )
            assert torch.allclose(got[i, c], ref, rtol=1e-10, atol=1e-9), (i, c, float(got[i, c]), float(ref))
    # masked steps contribute nothing
    mask = torch.ones(N, T, dtype=torch.bool)
    mask[:, 3:] = False
    assert torch.allclose(ctrl.log_prob(X, U, mask), ctrl.log_prob(X[:, :3], U[:, :3]))


def test_samples_follow_the_controller_distribution():
    ctrl = _random_controller(C=1, T=1, n=2, m=2)
    g = torch.Generator().manual_seed(3)
    x = torch.zeros(20_000, 2, dtype=torch.float64)
    u = ctrl.sample(x, 0, torch.zeros(20_000, dtype=torch.long), g)
    mean = ctrl.mean(x[:1], 0, [0])[0]
    assert torch.allclose(u.mean(0), mean, atol=0.05 * ctrl.cov[0, 0].diagonal().sqrt().max())
    assert torch.allclose(torch.cov(u.T), ctrl.cov[0, 0], rtol=0.05, atol=0.02)


def test_angle_deviation_is_wrapped():
    ctrl = _random_controller(C=1, T=4, n=2, m=1, wrap=(0,))
    X = torch.randn(3, 4, 2, dtype=torch.float64)
    U = torch.randn(3, 4, 1, dtype=torch.float64)
    shifted = X.clone()
    shifted[..., 0] += 2 * math.pi * torch.tensor([1.0, -2.0, 3.0], dtype=torch.float64)[:, None]
    assert torch.allclose(ctrl.log_prob(X, U), ctrl.log_prob(shifted, U))


def test_bad_covariance_and_shapes_are_refused():
    ctrl = _random_controller(C=1, T=2, n=2, m=1)
    with pytest.raises(ValueError, match="positive definite at condition 0"):
        LinearGaussianController(ctrl.X, ctrl.U, ctrl.K, -ctrl.cov)
    with pytest.raises(ValueError, match="LinearGaussianController.K: expected shape"):
        LinearGaussianController(ctrl.X, ctrl.U, ctrl.K[:, :1], ctrl.cov)
    with pytest.raises(ValueError, match="T' <= 2"):
        ctrl.log_prob(torch.zeros(1, 3, 2), torch.zeros(1, 3, 1))


def test_maxent_covariance_is_temperature_times_inverse_q_uu_on_a_linear_quadratic_problem():
    """One step of x' = A x + B u with cost ½ uᵀ R u + ½ x'ᵀ Qf x': Q_uu = R + Bᵀ Qf B exactly."""
    A = torch.tensor([[1.0, 0.1], [0.0, 1.0]], dtype=torch.float64)
    B = torch.tensor([[0.0], [0.1]], dtype=torch.float64)
    dyn = TorchDynamics(lambda x, u: x @ A.T + u @ B.T, 2, 1)
    R, Qf = 0.5 * torch.eye(1, dtype=torch.float64), 3.0 * torch.eye(2, dtype=torch.float64)
    cost = QuadraticCost(torch.zeros(2, 2, dtype=torch.float64), R, Q_final=Qf)
    solver = ILQR(dyn, cost, max_iterations=20, mu_init=1e-9, mu_min=1e-12)
    res = solver.solve(torch.tensor([[1.0, -1.0]], dtype=torch.float64), torch.zeros(1, 1, 1, dtype=torch.float64))
    ctrl = maxent_controller(solver, res, temperature=0.3)
    q_uu = R + B.T @ Qf @ B + res.mu[0] * torch.eye(1, dtype=torch.float64)
    assert torch.allclose(ctrl.cov[0, 0], 0.3 * torch.linalg.inv(q_uu), rtol=1e-8)
    capped = maxent_controller(solver, res, temperature=0.3, max_variance=0.01)
    assert torch.allclose(capped.cov[0, 0], torch.full((1, 1), 0.01, dtype=torch.float64))
    with pytest.raises(ValueError, match="temperature"):
        maxent_controller(solver, res, temperature=0.0)


def test_convexified_expansion_is_psd_and_keeps_convex_costs():
    g = torch.Generator().manual_seed(0)
    n, m = 2, 1
    H = torch.randn(3, 4, n + m, n + m, generator=g, dtype=torch.float64)
    H = H + H.transpose(-1, -2)  # indefinite
    exp = {
        "l_xx": H[..., :n, :n],
        "l_uu": H[..., n:, n:],
        "l_ux": H[..., n:, :n],
        "lf_xx": -torch.eye(n, dtype=torch.float64).expand(3, n, n),
    }
    out = convexify_expansion(exp)
    joint = torch.cat(
        [torch.cat([out["l_xx"], out["l_ux"].transpose(-1, -2)], -1), torch.cat([out["l_ux"], out["l_uu"]], -1)], -2
    )
    assert (torch.linalg.eigvalsh(joint) >= -1e-10).all()
    assert torch.allclose(out["lf_xx"], torch.zeros_like(out["lf_xx"]), atol=1e-12)
    psd = H @ H.transpose(-1, -2)  # already convex: unchanged
    exp_psd = {
        "l_xx": psd[..., :n, :n],
        "l_uu": psd[..., n:, n:],
        "l_ux": psd[..., n:, :n],
        "lf_xx": exp["lf_xx"].abs(),
    }
    out_psd = convexify_expansion(exp_psd)
    for key in ("l_xx", "l_uu", "l_ux"):
        assert torch.allclose(out_psd[key], exp_psd[key], atol=1e-9)


def test_convexified_ilqr_lowers_a_non_convex_cost_monotonically():
    """A cost with negative curvature in x (−x² far from the target) along a double integrator."""
    A = torch.tensor([[1.0, 0.1], [0.0, 1.0]], dtype=torch.float64)
    B = torch.tensor([[0.0], [0.1]], dtype=torch.float64)
    dyn = TorchDynamics(lambda x, u: x @ A.T + u @ B.T, 2, 1)

    class Bumpy:
        def running(self, x, u):
            return torch.log1p(x[..., 0] ** 2) - 0.3 * torch.exp(-((x[..., 0] - 1) ** 2)) + 0.01 * (u**2).sum(-1)

        def final(self, x):
            return x.new_zeros(x.shape[:-1])

    solver = ConvexifiedILQR(dyn, Bumpy(), max_iterations=30)
    res = solver.solve(torch.tensor([[3.0, 0.0], [-2.0, 1.0]], dtype=torch.float64), torch.zeros(2, 40, 1).double())
    assert (res.costs[1:] <= res.costs[:-1]).all()
    assert (res.cost < res.initial_cost).all()
    ctrl = maxent_controller(solver, res, max_variance=4.0)
    assert torch.isfinite(ctrl.cov).all() and (torch.linalg.eigvalsh(ctrl.cov) > 0).all()
