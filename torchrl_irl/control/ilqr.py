"""iLQR (Li & Todorov 2004; Tassa, Erez & Todorov 2012), batched over initial conditions.

Each iteration: linearise the dynamics along the nominal trajectory (any :class:`~torchrl_irl.control.dynamics.Dynamics`),
expand the cost to second order by autograd (:func:`quadratize`), solve the LQR subproblem with
Levenberg–Marquardt regularisation ``μ`` (:func:`~torchrl_irl.control.lqr.lqr_backward`), then a backtracking
line search on the forward pass ``u_t = ū_t + α k_t + K_t (x_t − x̄_t)`` through the true dynamics. A step is
accepted only if it lowers the cost, so the cost of every trajectory is monotone non-increasing. ``μ`` shrinks
by ``mu_factor`` after an accepted step and grows after a rejected one (or a ``Q_uu`` that is not positive
definite); a trajectory stops when the LQR model's predicted decrease (or a full step's actual one) falls
below ``tol`` relative to its cost, or when ``μ`` passes ``mu_max``.
"""

from __future__ import annotations

import logging
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Protocol

import torch

from torchrl_irl.control.dynamics import Dynamics
from torchrl_irl.control.lqr import lqr_backward

logger = logging.getLogger(__name__)

__all__ = ["ILQR", "ILQRResult", "TrajectoryCost", "quadratize", "trajectory_cost"]


class TrajectoryCost(Protocol):
    """A cost ``Σ_t running(x_t, u_t) + final(x_T)``; both elementwise over leading dimensions.

    ``running(X (B, T, n), U (B, T, m)) -> (B, T)`` may depend on the time index through its position in ``T``
    (GPS's multipliers ``λ_t``); ``final(x (B, n)) -> (B,)``.
    """

    def running(self, x: torch.Tensor, u: torch.Tensor) -> torch.Tensor: ...

    def final(self, x: torch.Tensor) -> torch.Tensor: ...


def trajectory_cost(cost: TrajectoryCost, X: torch.Tensor, U: torch.Tensor) -> torch.Tensor:
    """Total cost ``(B,)`` of states ``X (B, T + 1, n)`` and controls ``U (B, T, m)``."""
    return cost.running(X[:, :-1], U).sum(-1) + cost.final(X[:, -1])


def quadratize(fn, *args: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """Gradient and Hessian of a sample-separable scalar function by autograd.

    ``fn(*args)`` must be elementwise over the leading dimensions (row ``i`` of the output depends only on
    row ``i`` of every input). The inputs are concatenated into ``z`` of size ``d``; the Hessian takes ``d``
    backward passes of the gradient, whatever the batch size.

    Returns:
        ``(g, H)``: ``(..., d)`` and ``(..., d, d)``.
    """
    sizes = [a.shape[-1] for a in args]
    z = torch.cat([a.detach() for a in args], -1).requires_grad_(True)
    parts = torch.split(z, sizes, dim=-1)
    with torch.enable_grad():
        value = fn(*parts)
        if not value.requires_grad:  # a constant (e.g. no terminal cost)
            return torch.zeros_like(z).detach(), z.new_zeros(*z.shape, z.shape[-1])
        (g,) = torch.autograd.grad(value.sum(), z, create_graph=True, allow_unused=True)
        g = torch.zeros_like(z) if g is None else g
        rows = []
        for i in range(z.shape[-1]):
            if g.requires_grad:
                (h,) = torch.autograd.grad(g[..., i].sum(), z, retain_graph=True, allow_unused=True)
            else:
                h = None
            rows.append(torch.zeros_like(z) if h is None else h)
    H = torch.stack(rows, -2)
    return g.detach(), (0.5 * (H + H.transpose(-1, -2))).detach()


@dataclass
class ILQRResult:
    """Output of :meth:`ILQR.solve`; the controller is ``u_t = U_t + K_t (x_t − X_t)``.

    Attributes:
        X, U: optimised states ``(B, T + 1, n)`` and controls ``(B, T, m)``.
        K, k: the last backward pass's gains ``(B, T, m, n)`` and feed-forward terms ``(B, T, m)``.
        cost: final cost ``(B,)``; ``initial_cost``: the cost of the initial guess.
        costs: the cost after every iteration, ``(iterations + 1, B)`` (non-increasing per column).
        step_sizes: accepted line-search step per iteration, ``(iterations, B)`` (0: rejected or inactive).
        iterations: iterations that changed each trajectory's solve (accepted or not), ``(B,)``.
        converged: ``(B,)``, true where the predicted (or a full step's actual) relative decrease fell below
            ``tol``.
        mu: final regularisation ``(B,)``.
    """

    X: torch.Tensor
    U: torch.Tensor
    K: torch.Tensor
    k: torch.Tensor
    cost: torch.Tensor
    initial_cost: torch.Tensor
    costs: torch.Tensor
    step_sizes: torch.Tensor
    iterations: torch.Tensor
    converged: torch.Tensor
    mu: torch.Tensor

    def act(self, x: torch.Tensor, t: int) -> torch.Tensor:
        """The time-varying feedback controller's action at time ``t`` for states ``x (B, n)``."""
        return self.U[:, t] + (self.K[:, t] @ (x - self.X[:, t]).unsqueeze(-1)).squeeze(-1)


class ILQR:
    """Batched iLQR on a :class:`Dynamics` and a :class:`TrajectoryCost` (see the module docstring).

    Why 11 parameters: a network's options are its constructor's keyword arguments, as TorchRL's modules take theirs.

    Args:
        dynamics: the model to optimise through (its ``step`` is the forward pass, its ``linearize`` the
            backward pass's ``F_x, F_u``).
        cost: the trajectory cost.

    Keyword Args:
        max_iterations: iteration cap. ``tol``: relative cost-change convergence threshold.
        mu_init, mu_min, mu_max, mu_factor: the Levenberg–Marquardt schedule on ``Q_uu + μ I``.
        step_sizes: the line search's candidate ``α`` (tried together, the largest accepted wins).
        control_low, control_high: optional bounds; the forward pass clamps controls to them.

    Examples:
        >>> from torchrl_irl.control import PendulumCost, PendulumDynamics
        >>> solver = ILQR(PendulumDynamics(), PendulumCost(), max_iterations=5, control_low=-2.0, control_high=2.0)
        >>> res = solver.solve(torch.tensor([[3.0, 0.0]]), torch.zeros(1, 20, 1))
        >>> bool((res.costs[1:] <= res.costs[:-1]).all())
        True
    """

    def __init__(
        self,
        dynamics: Dynamics,
        cost: TrajectoryCost,
        *,
        max_iterations: int = 50,
        tol: float = 1e-6,
        mu_init: float = 1e-4,
        mu_min: float = 1e-8,
        mu_max: float = 1e8,
        mu_factor: float = 4.0,
        step_sizes: Sequence[float] = tuple(0.5**i for i in range(11)),
        control_low: float | torch.Tensor | None = None,
        control_high: float | torch.Tensor | None = None,
    ) -> None:
        if max_iterations < 0:
            raise ValueError(f"max_iterations: expected >= 0, got {max_iterations}.")
        if not step_sizes or any(a <= 0 or a > 1 for a in step_sizes):
            raise ValueError(f"step_sizes: expected values in (0, 1], got {list(step_sizes)}.")
        self.dynamics, self.cost = dynamics, cost
        self.max_iterations, self.tol = max_iterations, tol
        self.mu_init, self.mu_min, self.mu_max, self.mu_factor = mu_init, mu_min, mu_max, mu_factor
        self.step_sizes = sorted(step_sizes, reverse=True)
        self.control_low, self.control_high = control_low, control_high

    def _clamp(self, u: torch.Tensor) -> torch.Tensor:
        if self.control_low is None and self.control_high is None:
            return u
        low = None if self.control_low is None else torch.as_tensor(self.control_low, dtype=u.dtype)
        high = None if self.control_high is None else torch.as_tensor(self.control_high, dtype=u.dtype)
        return torch.clamp(u, low, high)

    def _forward(self, x0, X_ref, U_ref, K, k, alphas) -> tuple[torch.Tensor, torch.Tensor]:
        """Closed-loop rollouts for every ``α`` at once: batch ``(len(alphas) · B)``."""
        A = len(alphas)
        B, T = U_ref.shape[:2]
        alpha = torch.as_tensor(alphas, dtype=U_ref.dtype).repeat_interleave(B)[:, None]
        rep = lambda v: v.repeat(A, *([1] * (v.dim() - 1)))  # noqa: E731
        X_ref, U_ref, K, k = rep(X_ref), rep(U_ref), rep(K), rep(k)
        xs, us = [rep(x0)], []
        for t in range(T):
            dx = xs[-1] - X_ref[:, t]
            u = self._clamp(U_ref[:, t] + alpha * k[:, t] + (K[:, t] @ dx.unsqueeze(-1)).squeeze(-1))
            us.append(u)
            xs.append(self.dynamics.step(xs[-1], u, t))
        return torch.stack(xs, 1), torch.stack(us, 1)

    def expand(self, X: torch.Tensor, U: torch.Tensor) -> dict[str, torch.Tensor]:
        """Dynamics Jacobians and the cost's quadratic expansion along ``(X, U)`` (the LQR subproblem)."""
        n = X.shape[-1]
        F_x, F_u = self.dynamics.linearize(X[:, :-1], U)
        g, H = quadratize(self.cost.running, X[:, :-1], U)
        gf, Hf = quadratize(self.cost.final, X[:, -1])
        return {
            "F_x": F_x,
            "F_u": F_u,
            "l_x": g[..., :n],
            "l_u": g[..., n:],
            "l_xx": H[..., :n, :n],
            "l_uu": H[..., n:, n:],
            "l_ux": H[..., n:, :n],
            "lf_x": gf,
            "lf_xx": Hf,
        }

    def _backward(self, expansion: dict, mu: torch.Tensor):
        """The backward pass, raising ``μ`` of the rows whose ``Q_uu`` was not positive definite and retrying
        them (Tassa et al. 2012), until every row succeeds or its ``μ`` passes ``mu_max``."""
        gains = lqr_backward(**expansion, mu=mu, raise_on_failure=False)
        while gains.failed.any() and (mu[gains.failed] <= self.mu_max).any():
            mu = torch.where(gains.failed, (mu * self.mu_factor).clamp_min(self.mu_min), mu)
            retry = lqr_backward(**expansion, mu=mu, raise_on_failure=False)
            redo = gains.failed
            for name in ("K", "k", "V_x", "V_xx"):
                setattr(
                    gains,
                    name,
                    torch.where(
                        redo.view(-1, *([1] * (getattr(gains, name).dim() - 1))),
                        getattr(retry, name),
                        getattr(gains, name),
                    ),
                )
            gains.expected_reduction = tuple(
                torch.where(redo, r, g) for r, g in zip(retry.expected_reduction, gains.expected_reduction, strict=True)
            )
            gains.failed = torch.where(redo, retry.failed, gains.failed)
        return gains, mu

    def solve(self, x0: torch.Tensor, U_init: torch.Tensor) -> ILQRResult:
        """Optimise the controls of every initial condition ``x0 (B, n)`` from the guess ``U_init (B, T, m)``.

        Raises:
            ValueError: on horizon 0, mismatched shapes, or non-finite states in the initial rollout (naming
                the time step and the batch index).
        """
        if U_init.dim() != 3 or U_init.shape[0] != x0.shape[0]:
            raise ValueError(f"U_init: expected (B, T, m) with B = {x0.shape[0]}, got {tuple(U_init.shape)}.")
        B, T, m = U_init.shape
        if T == 0:
            raise ValueError("horizon 0: U_init has no time steps; iLQR needs a horizon T >= 1.")
        if x0.shape[-1] != self.dynamics.state_dim or m != self.dynamics.action_dim:
            raise ValueError(
                f"x0/U_init: expected state size {self.dynamics.state_dim} and control size "
                f"{self.dynamics.action_dim}, got {x0.shape[-1]} and {m}."
            )
        U = self._clamp(U_init.detach().clone())
        X = self.dynamics.rollout(x0.detach(), U)
        bad = ~torch.isfinite(X).all(-1)
        if bad.any():
            b, t = torch.nonzero(bad)[0].tolist()
            raise ValueError(
                f"the dynamics returned a non-finite state at t={t} (batch {b}) on the initial guess: check the model "
                "(NaN parameters, an unstable integrator) or start from a smaller control guess."
            )
        J = trajectory_cost(self.cost, X, U).detach()
        if not torch.isfinite(J).all():
            raise ValueError(f"the cost of the initial guess is not finite: {J.tolist()}; check the cost function.")
        initial = J.clone()
        mu = torch.full((B,), self.mu_init, dtype=X.dtype)
        active = torch.ones(B, dtype=torch.bool)
        converged = torch.zeros(B, dtype=torch.bool)
        iterations = torch.zeros(B, dtype=torch.long)
        costs, steps = [J.clone()], []
        expansion = self.expand(X, U)
        for _ in range(self.max_iterations):
            if not active.any():
                break
            gains, mu = self._backward(expansion, mu)
            Xc, Uc = self._forward(x0, X, U, gains.K, gains.k, self.step_sizes)
            Jc = trajectory_cost(self.cost, Xc, Uc).detach().view(len(self.step_sizes), B)
            Jc = torch.where(torch.isfinite(Jc), Jc, torch.full_like(Jc, float("inf")))
            ok = (Jc < J) & ~gains.failed & active  # strict decrease: the cost is monotone
            first = torch.where(ok.any(0), ok.float().argmax(0), torch.zeros(B, dtype=torch.long))
            accept = ok.any(0)
            idx = first * B + torch.arange(B)
            alpha = torch.as_tensor(self.step_sizes, dtype=X.dtype)[first]
            J_new = torch.where(accept, Jc[first, torch.arange(B)], J)
            rel = (J - J_new).abs() / J.abs().clamp_min(1e-12)
            X = torch.where(accept[:, None, None], Xc[idx], X)
            U = torch.where(accept[:, None, None], Uc[idx], U)
            iterations += active.long()
            steps.append(torch.where(accept, alpha, torch.zeros_like(alpha)))
            mu = torch.where(accept, (mu / self.mu_factor).clamp_min(self.mu_min), mu * self.mu_factor)
            # converged: the model predicts (almost) no further decrease, or a full step barely changed the cost
            d1, d2 = gains.expected_reduction
            predicted = (-(d1 + d2)).clamp_min(0) / J.abs().clamp_min(1e-12)
            newly = active & ~gains.failed & ((predicted < self.tol) | (accept & (alpha == 1.0) & (rel < self.tol)))
            converged |= newly
            gave_up = ~accept & (mu > self.mu_max)
            active &= ~(newly | gave_up)
            J = J_new
            costs.append(J.clone())
            if accept.any():
                expansion = self.expand(X, U)
        # the feedback gains of the returned controller: one more backward pass at the final trajectory
        gains, mu = self._backward(expansion, mu)
        return ILQRResult(
            X=X,
            U=U,
            K=gains.K,
            k=gains.k,
            cost=J,
            initial_cost=initial,
            costs=torch.stack(costs),
            step_sizes=torch.stack(steps) if steps else torch.zeros(0, B),
            iterations=iterations,
            converged=converged,
            mu=mu,
        )
