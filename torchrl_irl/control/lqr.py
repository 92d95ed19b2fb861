"""Finite-horizon, time-varying LQR: the backward Riccati pass shared by LQR and iLQR, batched over trajectories.

The problem on deviations ``δx, δu`` from a nominal trajectory (Li & Todorov 2004; Tassa, Erez & Todorov 2012)::

    δx_{t+1} = F_x,t δx_t + F_u,t δu_t
    cost     = Σ_t  [ℓ_x,tᵀ δx + ℓ_u,tᵀ δu + ½ δxᵀ ℓ_xx,t δx + ½ δuᵀ ℓ_uu,t δu + δuᵀ ℓ_ux,t δx]
               + ℓ_x,Tᵀ δx_T + ½ δx_Tᵀ ℓ_xx,T δx_T

is solved exactly by the Riccati recursion (``V`` is the quadratic value function)::

    Q_x = ℓ_x + F_xᵀ V_x           Q_u = ℓ_u + F_uᵀ V_x
    Q_xx = ℓ_xx + F_xᵀ V_xx F_x    Q_uu = ℓ_uu + F_uᵀ V_xx F_u + μ I    Q_ux = ℓ_ux + F_uᵀ V_xx F_x
    k = -Q_uu⁻¹ Q_u                K = -Q_uu⁻¹ Q_ux
    V_x = Q_x + Kᵀ Q_uu k + Kᵀ Q_u + Q_uxᵀ k
    V_xx = Q_xx + Kᵀ Q_uu K + Kᵀ Q_ux + Q_uxᵀ K

with the optimal control ``δu_t = k_t + K_t δx_t``. ``μ ≥ 0`` is iLQR's Levenberg–Marquardt term (zero for exact
LQR). Every tensor carries a leading batch dimension ``B`` (one problem per initial condition); time is the
second dimension.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch

__all__ = ["LQRGains", "lqr_backward", "solve_lqr"]


@dataclass
class LQRGains:
    """Output of :func:`lqr_backward`.

    Attributes:
        K: feedback gains, ``(B, T, m, n)``.
        k: feed-forward terms, ``(B, T, m)``.
        V_x: value gradient at ``t = 0``, ``(B, n)``.
        V_xx: value Hessian for every ``t = 0..T``, ``(B, T + 1, n, n)``.
        expected_reduction: ``(d1, d2)``, each ``(B,)``: the model's predicted cost change of a step scaled by
            ``α`` is ``α d1 + α² d2`` (used by iLQR's line search).
        failed: ``(B,)`` bool, true where ``Q_uu`` was not positive definite at some ``t`` (gains there are
            meaningless; iLQR raises ``μ`` and retries).
    """

    K: torch.Tensor
    k: torch.Tensor
    V_x: torch.Tensor
    V_xx: torch.Tensor
    expected_reduction: tuple[torch.Tensor, torch.Tensor]
    failed: torch.Tensor


def _check_shapes(F_x, F_u, l_x, l_u, l_xx, l_uu, l_ux, lf_x, lf_xx) -> tuple[int, int, int, int]:
    if F_x.dim() != 4 or F_x.shape[-1] != F_x.shape[-2]:
        raise ValueError(f"F_x: expected shape (B, T, n, n), got {tuple(F_x.shape)}.")
    B, T, n, _ = F_x.shape
    if T == 0:
        raise ValueError("horizon 0: the LQR problem needs at least one time step (got F_x with T = 0).")
    m = F_u.shape[-1]
    expected = {
        "F_u": (F_u, (B, T, n, m)),
        "l_x": (l_x, (B, T, n)),
        "l_u": (l_u, (B, T, m)),
        "l_xx": (l_xx, (B, T, n, n)),
        "l_uu": (l_uu, (B, T, m, m)),
        "l_ux": (l_ux, (B, T, m, n)),
        "lf_x": (lf_x, (B, n)),
        "lf_xx": (lf_xx, (B, n, n)),
    }
    for name, (value, shape) in expected.items():
        if tuple(value.shape) != shape:
            raise ValueError(f"{name}: expected shape {shape} (B={B}, T={T}, n={n}, m={m}), got {tuple(value.shape)}.")
    for name, value in {"F_x": F_x, **{k: v for k, (v, _) in expected.items()}}.items():
        if not torch.isfinite(value).all():
            idx = torch.nonzero(~torch.isfinite(value))[0].tolist()
            raise ValueError(
                f"{name} has a non-finite entry at index {idx}: the dynamics or the cost returned NaN/inf there "
                "(check the model and the nominal trajectory)."
            )
    return B, T, n, m


def lqr_backward(
    F_x: torch.Tensor,
    F_u: torch.Tensor,
    l_x: torch.Tensor,
    l_u: torch.Tensor,
    l_xx: torch.Tensor,
    l_uu: torch.Tensor,
    l_ux: torch.Tensor,
    lf_x: torch.Tensor,
    lf_xx: torch.Tensor,
    *,
    mu: torch.Tensor | float = 0.0,
    raise_on_failure: bool = True,
) -> LQRGains:
    """Backward Riccati pass of the time-varying LQR problem in the module docstring, batched over ``B``.

    Why it is long: one algorithm written as one sequence of steps; split, its order would be harder to check against the paper.

    Args:
        F_x, F_u: dynamics Jacobians ``(B, T, n, n)``, ``(B, T, n, m)``.
        l_x, l_u, l_xx, l_uu, l_ux: running-cost expansion ``(B, T, ·)``.
        lf_x, lf_xx: terminal-cost expansion ``(B, n)``, ``(B, n, n)``.

    Keyword Args:
        mu: Levenberg–Marquardt regularisation added to ``Q_uu``, a float or ``(B,)``.
        raise_on_failure: raise when ``Q_uu`` is not positive definite (exact LQR); iLQR passes ``False`` and
            reads ``failed`` instead.

    Raises:
        ValueError: on wrong shapes, horizon 0, non-finite inputs, or (``raise_on_failure``) a ``Q_uu`` that is
            not positive definite — the message names the time step and batch index.
    """
    B, T, n, m = _check_shapes(F_x, F_u, l_x, l_u, l_xx, l_uu, l_ux, lf_x, lf_xx)
    dtype, device = F_x.dtype, F_x.device
    mu = torch.as_tensor(mu, dtype=dtype, device=device).expand(B)
    eye_m = torch.eye(m, dtype=dtype, device=device)
    K = torch.zeros(B, T, m, n, dtype=dtype, device=device)
    k = torch.zeros(B, T, m, dtype=dtype, device=device)
    V_xx_all = torch.zeros(B, T + 1, n, n, dtype=dtype, device=device)
    V_x, V_xx = lf_x, 0.5 * (lf_xx + lf_xx.transpose(-1, -2))
    V_xx_all[:, T] = V_xx
    d1 = torch.zeros(B, dtype=dtype, device=device)
    d2 = torch.zeros(B, dtype=dtype, device=device)
    failed = torch.zeros(B, dtype=torch.bool, device=device)
    for t in range(T - 1, -1, -1):
        fx, fu = F_x[:, t], F_u[:, t]
        fxT, fuT = fx.transpose(-1, -2), fu.transpose(-1, -2)
        Q_x = l_x[:, t] + (fxT @ V_x.unsqueeze(-1)).squeeze(-1)
        Q_u = l_u[:, t] + (fuT @ V_x.unsqueeze(-1)).squeeze(-1)
        Q_xx = l_xx[:, t] + fxT @ V_xx @ fx
        Q_uu = l_uu[:, t] + fuT @ V_xx @ fu
        Q_uu = 0.5 * (Q_uu + Q_uu.transpose(-1, -2)) + mu[:, None, None] * eye_m
        Q_ux = l_ux[:, t] + fuT @ V_xx @ fx
        L, info = torch.linalg.cholesky_ex(Q_uu)
        bad = info != 0
        if bad.any():
            if raise_on_failure:
                b = int(torch.nonzero(bad)[0])
                eig = torch.linalg.eigvalsh(Q_uu[b]).min().item()
                raise ValueError(
                    f"Q_uu is not positive definite at t={t}, batch {b} (smallest eigenvalue {eig:.3g}): the control "
                    "cost Hessian l_uu must be positive definite for LQR (add a control penalty, or use iLQR's "
                    "regularisation mu > 0)."
                )
            failed |= bad
            # keep the recursion finite on the failed rows (no control there); the caller discards their gains
            Q_uu = torch.where(bad[:, None, None], eye_m.expand_as(Q_uu), Q_uu)
            Q_u = torch.where(bad[:, None], torch.zeros_like(Q_u), Q_u)
            Q_ux = torch.where(bad[:, None, None], torch.zeros_like(Q_ux), Q_ux)
            L = torch.linalg.cholesky(Q_uu)
        rhs = torch.cat([Q_u.unsqueeze(-1), Q_ux], dim=-1)
        sol = -torch.cholesky_solve(rhs, L)
        k_t, K_t = sol[..., 0], sol[..., 1:]
        K[:, t], k[:, t] = K_t, k_t
        KT = K_t.transpose(-1, -2)
        V_x = (
            Q_x
            + (KT @ (Q_uu @ k_t.unsqueeze(-1))).squeeze(-1)
            + (KT @ Q_u.unsqueeze(-1)).squeeze(-1)
            + (Q_ux.transpose(-1, -2) @ k_t.unsqueeze(-1)).squeeze(-1)
        )
        V_xx = Q_xx + KT @ Q_uu @ K_t + KT @ Q_ux + Q_ux.transpose(-1, -2) @ K_t
        V_xx = 0.5 * (V_xx + V_xx.transpose(-1, -2))
        V_xx_all[:, t] = V_xx
        d1 = d1 + (k_t * Q_u).sum(-1)
        d2 = d2 + 0.5 * (k_t.unsqueeze(-2) @ Q_uu @ k_t.unsqueeze(-1)).squeeze(-1).squeeze(-1)
    return LQRGains(K=K, k=k, V_x=V_x, V_xx=V_xx_all, expected_reduction=(d1, d2), failed=failed)


def solve_lqr(
    A: torch.Tensor,
    B: torch.Tensor,
    Q: torch.Tensor,
    R: torch.Tensor,
    x0: torch.Tensor,
    horizon: int,
    *,
    Q_final: torch.Tensor | None = None,
) -> tuple[LQRGains, torch.Tensor, torch.Tensor, torch.Tensor]:
    """Exact LQR for ``x_{t+1} = A x_t + B u_t`` and cost ``Σ_t ½(xᵀQx + uᵀRu) + ½ x_Tᵀ Q_final x_T``.

    ``A, B, Q, R`` are time-invariant ``(n, n), (n, m), (n, n), (m, m)`` or time-varying with a leading ``T``;
    ``x0`` is ``(B, n)`` (one problem per initial condition). ``Q`` and ``Q_final`` must be positive
    semi-definite, ``R`` positive definite.

    Returns:
        ``(gains, X, U, cost)``: the gains, the optimal states ``(B, T + 1, n)``, controls ``(B, T, m)`` and
        the optimal cost ``(B,)``.

    Examples:
        >>> A, B = torch.tensor([[1.0, 0.1], [0.0, 1.0]]), torch.tensor([[0.0], [0.1]])
        >>> gains, X, U, cost = solve_lqr(A, B, torch.eye(2), 0.1 * torch.eye(1), torch.ones(3, 2), 50)
        >>> X.shape, U.shape, cost.shape
        (torch.Size([3, 51, 2]), torch.Size([3, 50, 1]), torch.Size([3]))
    """
    if horizon <= 0:
        raise ValueError(f"horizon: expected a positive number of steps, got {horizon}.")
    n, m = A.shape[-1], B.shape[-1]
    Q_final = Q if Q_final is None else Q_final
    for name, mat in {"Q": Q, "Q_final": Q_final}.items():
        eig = torch.linalg.eigvalsh(0.5 * (mat + mat.transpose(-1, -2))).min().item()
        if eig < -1e-9 * max(1.0, mat.abs().max().item()):
            raise ValueError(
                f"{name} is not positive semi-definite (smallest eigenvalue {eig:.3g}): LQR needs a convex state "
                "cost; fix the cost matrix."
            )
    eig = torch.linalg.eigvalsh(0.5 * (R + R.transpose(-1, -2))).min().item()
    if eig <= 0:
        raise ValueError(f"R is not positive definite (smallest eigenvalue {eig:.3g}): add a control penalty.")
    Bsz = x0.shape[0]

    def tv(mat: torch.Tensor, shape: tuple[int, ...]) -> torch.Tensor:
        mat = mat if mat.dim() == len(shape) + 1 else mat.expand(horizon, *shape)
        return mat.expand(Bsz, horizon, *shape)

    F_x, F_u, l_xx, l_uu = tv(A, (n, n)), tv(B, (n, m)), tv(Q, (n, n)), tv(R, (m, m))
    zeros = x0.new_zeros
    gains = lqr_backward(
        F_x,
        F_u,
        zeros(Bsz, horizon, n),
        zeros(Bsz, horizon, m),
        l_xx,
        l_uu,
        zeros(Bsz, horizon, m, n),
        zeros(Bsz, n),
        Q_final.expand(Bsz, n, n),
    )
    X = [x0]
    U = []
    cost = zeros(Bsz)
    for t in range(horizon):
        x = X[-1]
        u = (gains.K[:, t] @ x.unsqueeze(-1)).squeeze(-1) + gains.k[:, t]
        cost = (
            cost
            + 0.5 * torch.einsum("bi,bij,bj->b", x, l_xx[:, t], x)
            + 0.5 * torch.einsum("bi,bij,bj->b", u, l_uu[:, t], u)
        )
        X.append((F_x[:, t] @ x.unsqueeze(-1)).squeeze(-1) + (F_u[:, t] @ u.unsqueeze(-1)).squeeze(-1))
        U.append(u)
    cost = cost + 0.5 * ((X[-1] @ Q_final) * X[-1]).sum(-1)
    return gains, torch.stack(X, 1), torch.stack(U, 1), cost
