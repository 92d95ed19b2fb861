"""Trajectory costs for iLQR: quadratic costs and the costs of the shipped control tasks.

Each cost has ``running(x (B, T, n), u (B, T, m)) -> (B, T)`` and ``final(x (B, n)) -> (B,)``, elementwise over
leading dimensions (:class:`~torchrl_irl.control.ilqr.TrajectoryCost`).
"""

from __future__ import annotations

import torch

from torchrl_irl.control.dynamics import angle_normalize

__all__ = ["PendulumCost", "QuadraticCost", "ReacherCost", "InvertedPendulumCost"]


class QuadraticCost:
    """``½ (x − x*)ᵀ Q (x − x*) + ½ uᵀ R u`` per step and ``½ (x_T − x*)ᵀ Q_final (x_T − x*)``."""

    def __init__(self, Q: torch.Tensor, R: torch.Tensor, Q_final: torch.Tensor | None = None, target=None) -> None:
        self.Q, self.R = Q, R
        self.Q_final = Q if Q_final is None else Q_final
        self.target = torch.zeros(Q.shape[-1], dtype=Q.dtype) if target is None else target

    def running(self, x: torch.Tensor, u: torch.Tensor) -> torch.Tensor:
        dx = x - self.target
        return 0.5 * ((dx @ self.Q) * dx).sum(-1) + 0.5 * ((u @ self.R) * u).sum(-1)

    def final(self, x: torch.Tensor) -> torch.Tensor:
        dx = x - self.target
        return 0.5 * ((dx @ self.Q_final) * dx).sum(-1)


class PendulumCost:
    """gymnasium ``Pendulum-v1``'s cost (minus its reward), exactly: ``angle_normalize(θ)² + 0.1 θ̇² + 0.001 u²``
    on the clipped torque. No terminal cost (the episode is truncated at 200 steps)."""

    def __init__(self, max_torque: float = 2.0) -> None:
        self.max_torque = max_torque

    def running(self, x: torch.Tensor, u: torch.Tensor) -> torch.Tensor:
        u = u[..., 0].clamp(-self.max_torque, self.max_torque)
        return angle_normalize(x[..., 0]) ** 2 + 0.1 * x[..., 1] ** 2 + 0.001 * u**2

    def final(self, x: torch.Tensor) -> torch.Tensor:
        return x.new_zeros(x.shape[:-1])


class InvertedPendulumCost:
    """A smooth surrogate of ``InvertedPendulum-v5``'s survival reward on ``x = (cart, angle, cart', angle')``.

    The env pays 1 per step while ``|angle| ≤ 0.2``: not differentiable, so iLQR minimises
    ``angle² + 0.01 cart² + 0.01 (angle'² + cart'²) + 0.001 u²`` instead; results are reported on the env reward.
    """

    def running(self, x: torch.Tensor, u: torch.Tensor) -> torch.Tensor:
        return x[..., 1] ** 2 + 0.01 * x[..., 0] ** 2 + 0.01 * (x[..., 2] ** 2 + x[..., 3] ** 2) + 1e-3 * (u**2).sum(-1)

    def final(self, x: torch.Tensor) -> torch.Tensor:
        return 10.0 * self.running(x, x.new_zeros(*x.shape[:-1], 1))


class ReacherCost:
    """``Reacher-v5``'s cost (minus its reward) on ``x = (qpos, qvel)``, 8-dimensional.

    The env's reward is ``−‖fingertip − target‖ − ‖u‖²`` (weights 1 and 1, v5 defaults); the distance's kink at
    zero is smoothed to ``√(d² + δ²) − δ`` (``δ = 0.01``) so that its Hessian exists. The fingertip follows from
    the arm's forward kinematics (links 0.1 and 0.11 as in ``reacher.xml``; the target sits at
    ``(q₂, q₃)``), checked against MuJoCo in the tests.
    """

    def __init__(self, *, delta: float = 0.01, control_weight: float = 1.0, final_weight: float = 0.0) -> None:
        self.delta, self.control_weight, self.final_weight = delta, control_weight, final_weight

    @staticmethod
    def fingertip(x: torch.Tensor) -> torch.Tensor:
        q0, q1 = x[..., 0], x[..., 1]
        return torch.stack(
            [0.1 * torch.cos(q0) + 0.11 * torch.cos(q0 + q1), 0.1 * torch.sin(q0) + 0.11 * torch.sin(q0 + q1)], -1
        )

    @staticmethod
    def target(x: torch.Tensor) -> torch.Tensor:
        return x[..., 2:4]

    def distance(self, x: torch.Tensor) -> torch.Tensor:
        d2 = ((self.fingertip(x) - self.target(x)) ** 2).sum(-1)
        return torch.sqrt(d2 + self.delta**2) - self.delta

    def running(self, x: torch.Tensor, u: torch.Tensor) -> torch.Tensor:
        return self.distance(x) + self.control_weight * (u**2).sum(-1)

    def final(self, x: torch.Tensor) -> torch.Tensor:
        return self.final_weight * self.distance(x)
