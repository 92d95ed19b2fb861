"""LQR against the closed-form Riccati recursion, a stacked least-squares solve and the DARE limit."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.linalg
import torch

from torchrl_irl.control import lqr_backward, solve_lqr


def _system(seed: int, n: int = 4, m: int = 2):
    g = torch.Generator().manual_seed(seed)
    A = torch.eye(n, dtype=torch.float64) + 0.3 * torch.randn(n, n, generator=g, dtype=torch.float64)
    B = torch.randn(n, m, generator=g, dtype=torch.float64)
    L = torch.randn(n, n, generator=g, dtype=torch.float64)
    Q = L @ L.T / n + 0.1 * torch.eye(n, dtype=torch.float64)
    R = 0.5 * torch.eye(m, dtype=torch.float64)
    return A, B, Q, R


def _riccati(A, B, Q, R, Qf, T):
    """The textbook recursion in numpy: P_T = Qf, K_t = -(R + BᵀPB)⁻¹ BᵀPA, P_t = Q + AᵀPA + AᵀPB K_t."""
    A, B, Q, R, P = (x.numpy() for x in (A, B, Q, R, Qf))
    Ks = []
    for _ in range(T):
        K = -np.linalg.solve(R + B.T @ P @ B, B.T @ P @ A)
        P = Q + A.T @ P @ A + A.T @ P @ B @ K
        Ks.append(K)
    return Ks[::-1], P


def test_gains_and_cost_match_closed_form_riccati():
    A, B, Q, R = _system(0)
    T, x0 = 15, torch.randn(5, 4, generator=torch.Generator().manual_seed(1), dtype=torch.float64)
    gains, X, U, cost = solve_lqr(A, B, Q, R, x0, T, Q_final=2 * Q)
    Ks, P0 = _riccati(A, B, Q, R, 2 * Q, T)
    for t in range(T):
        for b in range(5):  # batched over initial conditions: the same gains for each
            np.testing.assert_allclose(gains.K[b, t].numpy(), Ks[t], rtol=1e-9, atol=1e-10)
    np.testing.assert_allclose(gains.V_xx[:, 0].numpy(), np.broadcast_to(P0, (5, 4, 4)), rtol=1e-9)
    torch.testing.assert_close(cost, 0.5 * ((x0 @ torch.as_tensor(P0)) * x0).sum(-1), rtol=1e-9, atol=1e-10)
    assert gains.k.abs().max() < 1e-12  # no linear terms: no feed-forward


def test_open_loop_optimum_matches_stacked_least_squares():
    """The optimal controls, found independently as one quadratic program in all T·m controls."""
    A, B, Q, R = _system(2, n=3, m=1)
    T, x0 = 10, torch.tensor([[1.0, -0.5, 0.3]], dtype=torch.float64)
    _, X, U, cost = solve_lqr(A, B, Q, R, x0, T)
    n, m = 3, 1
    # x_t = A^t x0 + Σ_{j<t} A^{t-1-j} B u_j  ->  X = G x0 + H U
    G = torch.cat([torch.linalg.matrix_power(A, t) for t in range(T + 1)])
    H = torch.zeros((T + 1) * n, T * m, dtype=torch.float64)
    for t in range(1, T + 1):
        for j in range(t):
            H[t * n : (t + 1) * n, j * m : (j + 1) * m] = torch.linalg.matrix_power(A, t - 1 - j) @ B
    Qbig = torch.block_diag(*([Q] * (T + 1)))
    Rbig = torch.block_diag(*([R] * T))
    u_star = -torch.linalg.solve(H.T @ Qbig @ H + Rbig, H.T @ Qbig @ G @ x0[0])
    torch.testing.assert_close(U[0].reshape(-1), u_star, rtol=1e-8, atol=1e-10)
    x_star = G @ x0[0] + H @ u_star
    torch.testing.assert_close(cost[0], 0.5 * x_star @ Qbig @ x_star + 0.5 * u_star @ Rbig @ u_star)


def test_long_horizon_reaches_the_dare_solution():
    A, B, Q, R = _system(3)
    gains, *_ = solve_lqr(A, B, Q, R, torch.zeros(1, 4, dtype=torch.float64), 300)
    P = scipy.linalg.solve_discrete_are(A.numpy(), B.numpy(), Q.numpy(), R.numpy())
    K_inf = -np.linalg.solve(R.numpy() + B.numpy().T @ P @ B.numpy(), B.numpy().T @ P @ A.numpy())
    np.testing.assert_allclose(gains.V_xx[0, 0].numpy(), P, rtol=1e-7)
    np.testing.assert_allclose(gains.K[0, 0].numpy(), K_inf, rtol=1e-7, atol=1e-9)


def test_bad_input_errors():
    A, B, Q, R = _system(4)
    x0 = torch.zeros(2, 4, dtype=torch.float64)
    with pytest.raises(ValueError, match="horizon"):
        solve_lqr(A, B, Q, R, x0, 0)
    with pytest.raises(ValueError, match="Q is not positive semi-definite"):
        solve_lqr(A, B, Q - 10 * torch.eye(4, dtype=torch.float64), R, x0, 5)
    with pytest.raises(ValueError, match="R is not positive definite"):
        solve_lqr(A, B, Q, -R, x0, 5)
    z = torch.zeros
    args = dict(
        F_x=A.expand(2, 3, 4, 4).clone(),
        F_u=B.expand(2, 3, 4, 2),
        l_x=z(2, 3, 4),
        l_u=z(2, 3, 2),
        l_xx=Q.expand(2, 3, 4, 4),
        l_uu=(-R).expand(2, 3, 2, 2),
        l_ux=z(2, 3, 2, 4),
        lf_x=z(2, 4),
        lf_xx=z(2, 4, 4),
    )
    with pytest.raises(ValueError, match=r"Q_uu is not positive definite at t=2, batch 0"):
        lqr_backward(**{k: v.double() for k, v in args.items()})
    args["l_uu"] = R.expand(2, 3, 2, 2)
    args["F_x"][1, 1, 0, 0] = float("nan")
    with pytest.raises(ValueError, match=r"F_x has a non-finite entry at index \[1, 1, 0, 0\]"):
        lqr_backward(**{k: v.double() for k, v in args.items()})
    with pytest.raises(ValueError, match="horizon 0"):
        lqr_backward(
            **{k: v[:, :0].double() if v.dim() > 3 or k in ("l_x", "l_u") else v.double() for k, v in args.items()}
        )
