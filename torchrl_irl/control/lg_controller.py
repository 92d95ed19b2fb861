r"""Time-varying linear-Gaussian controllers from iLQR: the MaxEnt-LQR covariance and exact trajectory densities.

The stochastic controller that Guided Cost Learning's trajectory-optimising sampler draws from (Finn, Levine &
Abbeel 2016, arXiv:1603.00448, Sec. 4, after Levine & Abbeel 2014, arXiv:1501.05611)::

    q(u_t | x_t) = N(u_t; ū_t + K_t (x_t − x̄_t), Σ_t),    Σ_t = temperature · Q_uu,t⁻¹

around an iLQR solution ``(x̄, ū, K)``. ``Q_uu,t = ℓ_uu,t + F_u,tᵀ V_xx,t+1 F_u,t + μ I`` is the control Hessian
of the Q-function of the last backward pass (``μ``: iLQR's final Levenberg–Marquardt term, so that it is
positive definite). With ``temperature = 1`` this is the maximum-entropy solution of the local LQR problem
(``argmin_q E_q[c(τ)] − H(q)``: ``q ∝ exp(−Q(x, u))``, Gaussian with precision ``Q_uu``); a lower temperature
narrows it. Eigenvalues of ``Σ_t`` are capped at ``max_variance`` (a flat learned cost would otherwise give a
near-infinite spread); the cap is part of the distribution sampled from, so the densities stay exact.

The mean is the optimised trajectory's feedback law ``ū_t + K_t (x_t − x̄_t)`` (iLQR's feed-forward step
``k_t`` is left out: at the returned solution it is the next, not yet line-searched, step). ``wrap`` lists
state dimensions that are angles: their deviation ``x_t − x̄_t`` is taken modulo 2π (``Pendulum-v1``'s θ, whose
observation only fixes it up to 2π). :meth:`LinearGaussianController.log_prob` is
``Σ_t log N(u_t; …)`` in log space (Cholesky factors; no density is exponentiated).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import torch

from torchrl_irl.control.dynamics import angle_normalize
from torchrl_irl.control.ilqr import ILQR, ILQRResult
from torchrl_irl.control.lqr import lqr_backward

__all__ = ["ConvexifiedILQR", "LinearGaussianController", "convexify_expansion", "maxent_controller"]


def convexify_expansion(expansion: dict[str, torch.Tensor], *, floor: float = 0.0) -> dict[str, torch.Tensor]:
    """Project each step's joint cost Hessian ``[[ℓ_xx, ℓ_uxᵀ], [ℓ_ux, ℓ_uu]]`` (and ``ℓf_xx``) onto the matrices
    with eigenvalues ``>= floor`` (``eigh``, eigenvalues clamped; gradients unchanged).

    A learned cost network is not convex: along an unstable system (the pendulum near upright) a negative
    curvature in ``x`` accumulates through ``V_xx`` over the horizon until no ``μ`` makes ``Q_uu`` positive
    definite. With positive semi-definite blocks every ``V_xx`` and ``Q_uu`` of the backward pass is positive
    semi-definite, as for a quadratic cost (the Gauss–Newton role the paper's ``‖A y(x) + b‖²`` form plays).
    """
    n = expansion["l_xx"].shape[-1]
    top = torch.cat([expansion["l_xx"], expansion["l_ux"].transpose(-1, -2)], -1)
    bottom = torch.cat([expansion["l_ux"], expansion["l_uu"]], -1)
    H = torch.cat([top, bottom], -2)
    val, vec = torch.linalg.eigh(0.5 * (H + H.transpose(-1, -2)))
    H = vec @ torch.diag_embed(val.clamp_min(floor)) @ vec.transpose(-1, -2)
    H = 0.5 * (H + H.transpose(-1, -2))
    val_f, vec_f = torch.linalg.eigh(0.5 * (expansion["lf_xx"] + expansion["lf_xx"].transpose(-1, -2)))
    out = dict(expansion)
    out["l_xx"], out["l_uu"], out["l_ux"] = H[..., :n, :n], H[..., n:, n:], H[..., n:, :n]
    out["lf_xx"] = vec_f @ torch.diag_embed(val_f.clamp_min(floor)) @ vec_f.transpose(-1, -2)
    return out


class ConvexifiedILQR(ILQR):
    """:class:`~torchrl_irl.control.ilqr.ILQR` whose backward pass uses :func:`convexify_expansion` of the cost's
    autograd expansion (a Hessian modification for non-convex costs). The line search still measures the true
    cost, so every accepted step lowers it, as in ``ILQR``.

    Keyword Args:
        hessian_floor: the eigenvalue floor (default 0: positive semi-definite).
        **kwargs: :class:`~torchrl_irl.control.ilqr.ILQR`'s options.
    """

    def __init__(self, dynamics, cost, *, hessian_floor: float = 0.0, **kwargs) -> None:
        super().__init__(dynamics, cost, **kwargs)
        self.hessian_floor = float(hessian_floor)

    def expand(self, X: torch.Tensor, U: torch.Tensor) -> dict[str, torch.Tensor]:
        return convexify_expansion(super().expand(X, U), floor=self.hessian_floor)


@dataclass
class LinearGaussianController:
    """``C`` time-varying linear-Gaussian controllers ``N(ū_t + K_t (x_t − x̄_t), Σ_t)``, one per condition.

    Attributes:
        X: nominal states ``(C, T + 1, n)``. ``U``: nominal controls ``(C, T, m)``. ``K``: gains ``(C, T, m, n)``.
        cov: covariances ``(C, T, m, m)`` (symmetric positive definite).
        wrap: state dimensions whose deviation is taken modulo 2π.

    Examples:
        >>> C, T, n, m = 2, 5, 2, 1
        >>> ctrl = LinearGaussianController(torch.zeros(C, T + 1, n), torch.zeros(C, T, m), torch.zeros(C, T, m, n),
        ...                                 torch.eye(m).expand(C, T, m, m).clone())
        >>> x, u = torch.zeros(3, T, n), torch.zeros(3, T, m)
        >>> lp = ctrl.log_prob(x, u)  # (3 trajectories, C controllers)
        >>> lp.shape, bool(torch.allclose(lp, torch.full((3, C), -0.5 * T * math.log(2 * math.pi))))
        (torch.Size([3, 2]), True)
    """

    X: torch.Tensor
    U: torch.Tensor
    K: torch.Tensor
    cov: torch.Tensor
    wrap: tuple[int, ...] = ()

    def __post_init__(self) -> None:
        C, T, m = self.U.shape
        n = self.X.shape[-1]
        shapes = {"X": (C, T + 1, n), "K": (C, T, m, n), "cov": (C, T, m, m)}
        for name, shape in shapes.items():
            if tuple(getattr(self, name).shape) != shape:
                raise ValueError(
                    f"LinearGaussianController.{name}: expected shape {shape} (C={C}, T={T}, n={n}, m={m}), got "
                    f"{tuple(getattr(self, name).shape)}."
                )
        L, info = torch.linalg.cholesky_ex(self.cov)
        if (info != 0).any():
            c, t = torch.nonzero(info != 0)[0].tolist()
            raise ValueError(f"LinearGaussianController.cov is not positive definite at condition {c}, t={t}.")
        self.scale_tril = L
        self.wrap = tuple(int(i) for i in self.wrap)

    @property
    def num_conditions(self) -> int:
        return self.U.shape[0]

    @property
    def horizon(self) -> int:
        return self.U.shape[1]

    def _deviation(self, x: torch.Tensor, xbar: torch.Tensor) -> torch.Tensor:
        dx = x - xbar
        if self.wrap:
            idx = list(self.wrap)
            dx = dx.clone()
            dx[..., idx] = angle_normalize(dx[..., idx])
        return dx

    def mean(self, x: torch.Tensor, t: int, condition: torch.Tensor | Sequence[int]) -> torch.Tensor:
        """Mean action ``(B, m)`` at time ``t`` for states ``x (B, n)`` under the controllers ``condition (B,)``."""
        c = torch.as_tensor(condition, dtype=torch.long)
        dx = self._deviation(x.to(self.X.dtype), self.X[c, t])
        return self.U[c, t] + (self.K[c, t] @ dx.unsqueeze(-1)).squeeze(-1)

    def sample(
        self, x: torch.Tensor, t: int, condition: torch.Tensor | Sequence[int], generator: torch.Generator | None = None
    ) -> torch.Tensor:
        """One action ``(B, m)`` per state from ``N(mean, Σ_t)`` (``generator`` seeds the noise)."""
        c = torch.as_tensor(condition, dtype=torch.long)
        mu = self.mean(x, t, c)
        eps = torch.randn(mu.shape, generator=generator, dtype=mu.dtype)
        return mu + (self.scale_tril[c, t] @ eps.unsqueeze(-1)).squeeze(-1)

    def log_prob(self, X: torch.Tensor, U: torch.Tensor, mask: torch.Tensor | None = None) -> torch.Tensor:
        """``log q_c(τ) = Σ_t log N(u_t; ū_c,t + K_c,t (x_t − x̄_c,t), Σ_c,t)`` of every trajectory under every
        controller: ``X (N, T', n)``, ``U (N, T', m)`` with ``T' ≤ T`` → ``(N, C)`` float64.

        ``mask (N, T')`` (optional) keeps only the real steps (an absorbing or padded step contributes 0).
        """
        N, Tp, m = U.shape
        if Tp > self.horizon or X.shape[:2] != U.shape[:2] or X.shape[-1] != self.X.shape[-1]:
            raise ValueError(
                f"log_prob: expected X (N, T', {self.X.shape[-1]}) and U (N, T', {m}) with T' <= {self.horizon}, got "
                f"{tuple(X.shape)} and {tuple(U.shape)}."
            )
        X, U = X.to(torch.float64), U.to(torch.float64)
        dx = self._deviation(X[:, None], self.X[None, :, :Tp].to(torch.float64))  # (N, C, T', n)
        mean = self.U[None, :, :Tp] + (self.K[None, :, :Tp] @ dx.unsqueeze(-1)).squeeze(-1)
        diff = (U[:, None] - mean).unsqueeze(-1)  # (N, C, T', m, 1)
        L = self.scale_tril[None, :, :Tp].to(torch.float64).expand(N, -1, -1, -1, -1)
        z = torch.linalg.solve_triangular(L, diff, upper=False).squeeze(-1)
        half_logdet = torch.log(torch.diagonal(L, dim1=-2, dim2=-1)).sum(-1)
        step = -0.5 * z.pow(2).sum(-1) - half_logdet - 0.5 * m * math.log(2 * math.pi)  # (N, C, T')
        if mask is not None:
            step = torch.where(mask.to(torch.bool)[:, None, :], step, torch.zeros_like(step))
        return step.sum(-1)


def maxent_controller(
    solver: ILQR,
    result: ILQRResult,
    *,
    temperature: float = 1.0,
    max_variance: float | None = None,
    wrap: Sequence[int] = (),
) -> LinearGaussianController:
    """The linear-Gaussian controllers ``N(ū_t + K_t (x_t − x̄_t), temperature · Q_uu,t⁻¹)`` of an iLQR solution.

    Re-expands the dynamics and the cost along ``(result.X, result.U)`` (``solver.expand``), runs the backward
    pass with the solution's ``μ`` (raised, as iLQR does, where ``Q_uu`` is not positive definite) and forms
    ``Q_uu,t = ℓ_uu,t + F_u,tᵀ V_xx,t+1 F_u,t + μ I`` (see the module docstring).

    Args:
        solver: the :class:`~torchrl_irl.control.ilqr.ILQR` that produced ``result`` (its dynamics and cost).
        result: the solution.

    Keyword Args:
        temperature: scales the covariance (1: the MaxEnt-LQR solution). Must be > 0.
        max_variance: cap on the eigenvalues of ``Σ_t`` (``None``: no cap).
        wrap: angle state dimensions (see the module docstring).

    Raises:
        ValueError: on a non-positive temperature or ``max_variance``, or when ``Q_uu`` stays indefinite up to
            ``solver.mu_max``.
    """
    if not temperature > 0:
        raise ValueError(f"temperature: expected > 0 (1 = the MaxEnt-LQR covariance Q_uu⁻¹), got {temperature}.")
    if max_variance is not None and not max_variance > 0:
        raise ValueError(f"max_variance: expected > 0 or None, got {max_variance}.")
    expansion = solver.expand(result.X, result.U)
    mu = result.mu.clone()
    gains = lqr_backward(**expansion, mu=mu, raise_on_failure=False)
    while gains.failed.any():
        if (mu[gains.failed] > solver.mu_max).any():
            b = int(torch.nonzero(gains.failed)[0])
            raise ValueError(
                f"maxent_controller: Q_uu is not positive definite for condition {b} even with mu > {solver.mu_max:g}; "
                "the cost is not convex enough in u along the solution (add a control cost)."
            )
        mu = torch.where(gains.failed, (mu * solver.mu_factor).clamp_min(solver.mu_min), mu)
        gains = lqr_backward(**expansion, mu=mu, raise_on_failure=False)
    F_u = expansion["F_u"]
    V_next = gains.V_xx[:, 1:]  # V_xx,t+1 for t = 0..T-1
    m = F_u.shape[-1]
    Q_uu = expansion["l_uu"] + F_u.transpose(-1, -2) @ V_next @ F_u
    Q_uu = 0.5 * (Q_uu + Q_uu.transpose(-1, -2)) + mu[:, None, None, None] * torch.eye(m, dtype=Q_uu.dtype)
    eigval, eigvec = torch.linalg.eigh(Q_uu)
    floor = 1e-12 if max_variance is None else temperature / max_variance
    variances = temperature / eigval.clamp_min(floor)
    cov = eigvec @ torch.diag_embed(variances) @ eigvec.transpose(-1, -2)
    cov = 0.5 * (cov + cov.transpose(-1, -2))
    return LinearGaussianController(result.X, result.U, gains.K, cov, tuple(wrap))
