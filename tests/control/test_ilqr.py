"""iLQR: exact on linear-quadratic problems, a stationary point on a nonlinear one, monotone cost, clear errors;
the autograd cost expansion against finite differences."""

from __future__ import annotations

import pytest
import torch

from torchrl_irl.control import (
    ILQR,
    PendulumCost,
    PendulumDynamics,
    QuadraticCost,
    ReacherCost,
    TorchDynamics,
    quadratize,
    solve_lqr,
    trajectory_cost,
)

D = torch.float64


def _linear(seed=0, n=3, m=2):
    g = torch.Generator().manual_seed(seed)
    A = torch.eye(n, dtype=D) + 0.2 * torch.randn(n, n, generator=g, dtype=D)
    B = torch.randn(n, m, generator=g, dtype=D)
    return A, B, torch.eye(n, dtype=D), 0.3 * torch.eye(m, dtype=D)


def test_linear_quadratic_problem_is_solved_exactly():
    A, B, Q, R = _linear()
    x0 = torch.randn(4, 3, generator=torch.Generator().manual_seed(1), dtype=D)
    dyn = TorchDynamics(lambda x, u: x @ A.T + u @ B.T, 3, 2)
    solver = ILQR(dyn, QuadraticCost(Q, R), max_iterations=5, mu_init=0.0, mu_min=0.0)
    res = solver.solve(x0, torch.randn(4, 12, 2, generator=torch.Generator().manual_seed(2), dtype=D))
    _, X, U, cost = solve_lqr(A, B, Q, R, x0, 12)
    assert (res.step_sizes[0] == 1.0).all()  # the first Newton step is exact: a full step, accepted
    torch.testing.assert_close(res.U, U, rtol=1e-8, atol=1e-9)
    torch.testing.assert_close(res.cost, cost, rtol=1e-10, atol=1e-10)


def _hanging_pendulum(x, u):
    """A pendulum about its stable bottom (θ = 0), no clipping: smooth dynamics, one optimum near the bottom."""
    omega = x[..., 1] + 0.05 * (-15.0 * torch.sin(x[..., 0]) + 3.0 * u[..., 0])
    return torch.stack([x[..., 0] + 0.05 * omega, omega], -1)


def test_nonlinear_problem_converges_to_a_stationary_point_with_monotone_cost():
    """∇_U J = 0 at the solution (autograd through the rollout), and the same cost as L-BFGS single shooting."""
    dyn = TorchDynamics(_hanging_pendulum, 2, 1)
    cost = QuadraticCost(torch.diag(torch.tensor([1.0, 0.1], dtype=D)), 0.01 * torch.eye(1, dtype=D))
    x0 = torch.tensor([[1.0, 0.0], [-0.5, 2.0], [2.0, -1.0]], dtype=D)
    res = ILQR(dyn, cost, max_iterations=100, tol=1e-12).solve(x0, torch.zeros(3, 30, 1, dtype=D))
    assert res.converged.all(), res.iterations
    assert (res.costs[1:] <= res.costs[:-1]).all()  # monotone
    assert (res.cost < 0.5 * res.initial_cost).all()
    U = res.U.clone().requires_grad_(True)
    (grad,) = torch.autograd.grad(trajectory_cost(cost, dyn.rollout(x0, U), U).sum(), U)
    assert grad.abs().max() < 1e-5, grad.abs().max()
    # independent solver: L-BFGS on the controls, single shooting
    U2 = torch.zeros(3, 30, 1, dtype=D, requires_grad=True)
    opt = torch.optim.LBFGS(
        [U2], max_iter=500, tolerance_grad=1e-12, tolerance_change=1e-14, line_search_fn="strong_wolfe"
    )

    def closure():
        opt.zero_grad()
        J = trajectory_cost(cost, dyn.rollout(x0, U2), U2).sum()
        J.backward()
        return J

    opt.step(closure)
    torch.testing.assert_close(res.cost, trajectory_cost(cost, dyn.rollout(x0, U2), U2).detach(), rtol=1e-6, atol=1e-8)


def test_feedback_controller_reproduces_the_trajectory():
    res = ILQR(PendulumDynamics(), PendulumCost(), max_iterations=20).solve(
        torch.tensor([[1.0, 0.0]], dtype=D), torch.zeros(1, 25, 1, dtype=D)
    )
    x = res.X[:, 0]
    for t in range(25):
        x = PendulumDynamics().step(x, res.act(x, t), t)
    torch.testing.assert_close(x, res.X[:, -1])


def test_autograd_cost_expansion_matches_finite_differences():
    cost = ReacherCost()
    g = torch.Generator().manual_seed(0)
    x, u = 0.3 * torch.randn(5, 8, generator=g, dtype=D), 0.5 * torch.randn(5, 2, generator=g, dtype=D)
    grad, hess = quadratize(cost.running, x, u)
    z = torch.cat([x, u], -1)
    f = lambda z: cost.running(z[..., :8], z[..., 8:])  # noqa: E731
    eps = 1e-5
    for i in range(10):
        e = torch.zeros(10, dtype=D)
        e[i] = eps
        fd_grad = (f(z + e) - f(z - e)) / (2 * eps)
        torch.testing.assert_close(grad[:, i], fd_grad, rtol=1e-6, atol=1e-8)
        g_plus, _ = quadratize(cost.running, (z + e)[:, :8], (z + e)[:, 8:])
        g_minus, _ = quadratize(cost.running, (z - e)[:, :8], (z - e)[:, 8:])
        torch.testing.assert_close(hess[:, i], (g_plus - g_minus) / (2 * eps), rtol=1e-5, atol=1e-6)


def test_bad_input_errors():
    cost = PendulumCost()
    with pytest.raises(ValueError, match="horizon 0"):
        ILQR(PendulumDynamics(), cost).solve(torch.zeros(2, 2, dtype=D), torch.zeros(2, 0, 1, dtype=D))
    nan_after_3 = TorchDynamics(lambda x, u: x + u * torch.where(x[..., :1] > 2.5, torch.nan, 1.0), 2, 1)
    with pytest.raises(ValueError, match=r"non-finite state at t=4 \(batch 0\)"):
        ILQR(nan_after_3, cost).solve(torch.tensor([[0.0, 0.0], [0.5, 0.0]], dtype=D), torch.ones(2, 6, 1, dtype=D))
    with pytest.raises(ValueError, match="expected state size 2"):
        ILQR(PendulumDynamics(), cost).solve(torch.zeros(2, 3, dtype=D), torch.zeros(2, 5, 1, dtype=D))
