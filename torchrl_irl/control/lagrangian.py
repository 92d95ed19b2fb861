"""The trajectory step of Guided Policy Search: the task cost plus the policy-coupling terms of the augmented
Lagrangian, as a :class:`~torchrl_irl.control.ilqr.TrajectoryCost` for iLQR."""

from __future__ import annotations

from collections.abc import Callable

import torch

from torchrl_irl.control.ilqr import TrajectoryCost

__all__ = ["AugmentedLagrangianCost"]


class AugmentedLagrangianCost:
    """``c(x_t, u_t) + λ_tᵀ (π_θ(o(x_t)) − u_t) + ρ/2 ‖π_θ(o(x_t)) − u_t‖²`` per step; the task's final cost.

    The GPS deck's step 1, ``τ ← argmin_τ L(τ, θ, λ)``, with the augmented-Lagrangian penalty: iLQR expands
    this cost by autograd, so the policy's Jacobian in the state enters the LQR subproblem.

    Args:
        base: the task cost. ``policy``: plain-tensor policy ``obs -> action`` (frozen during this step).
        observation: ``x -> obs``. ``multipliers``: ``λ (B, T, m)``. ``rho``: ``ρ ≥ 0``.
    """

    def __init__(
        self,
        base: TrajectoryCost,
        policy: Callable[[torch.Tensor], torch.Tensor],
        observation: Callable[[torch.Tensor], torch.Tensor],
        multipliers: torch.Tensor,
        rho: float,
    ) -> None:
        if rho < 0:
            raise ValueError(f"rho: expected >= 0, got {rho}.")
        self.base, self.policy, self.observation = base, policy, observation
        self.multipliers, self.rho = multipliers, float(rho)

    def residual(self, x: torch.Tensor, u: torch.Tensor) -> torch.Tensor:
        """``π_θ(o(x)) − u``, ``(B, T, m)``."""
        return self.policy(self.observation(x)) - u

    def running(self, x: torch.Tensor, u: torch.Tensor) -> torch.Tensor:
        lam = self.multipliers
        if x.shape[0] != lam.shape[0]:  # iLQR's line search stacks several candidates per condition
            lam = lam.repeat(x.shape[0] // lam.shape[0], 1, 1)
        r = self.residual(x, u)
        return self.base.running(x, u) + (lam * r).sum(-1) + 0.5 * self.rho * r.pow(2).sum(-1)

    def final(self, x: torch.Tensor) -> torch.Tensor:
        return self.base.final(x)
