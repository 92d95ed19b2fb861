"""Guided Policy Search's supervised policy step as a TorchRL :class:`~torchrl.objectives.LossModule`."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

from tensordict import TensorDict, TensorDictBase
from tensordict.nn import TensorDictModule
from tensordict.utils import NestedKey
from torchrl.objectives import LossModule

from torchrl_irl.torchrl_compat import reduce_loss

__all__ = ["GPSPolicyLoss"]


class GPSPolicyLoss(LossModule):
    """The θ-step of Guided Policy Search by dual gradient descent: the policy's part of the augmented Lagrangian.

    GPS (Levine & Koltun 2013; Mordatch & Todorov 2014, the ADMM/dual form; lecture deck ``000_…``, "Guided
    Policy Search") solves ``min_{τ,θ} c(τ) s.t. u_t = π_θ(x_t)`` through the Lagrangian
    ``L(τ, θ, λ) = c(τ) + Σ_t λ_tᵀ (π_θ(x_t) − u_t)``, augmented with ``ρ/2 ‖π_θ(x_t) − u_t‖²``. With the
    trajectories ``τ`` fixed, ``c(τ)`` is constant and the policy minimises, per pair ``(x_t, u_t)``::

        loss_gps = λ_tᵀ (π_θ(x_t) − u_t) + ρ/2 ‖π_θ(x_t) − u_t‖²

    — supervised regression onto the optimised controls, shifted by the multipliers (the minimiser of one
    term is ``π_θ(x_t) = u_t − λ_t / ρ``). Without the quadratic term (``ρ = 0``, the deck's bare Lagrangian)
    the objective is linear in ``π_θ`` and unbounded below, so ``rho`` must be positive.

    Args:
        actor_network: the deterministic policy (a ``TensorDictModule`` writing its action to ``out_keys[0]``).

    Keyword Args:
        rho: the penalty weight ``ρ > 0`` (the GPS loop updates it through :attr:`rho`).
        reduction: ``"none" | "mean" | "sum"`` over the pairs.

    Keys read: the actor's ``in_keys``, ``action`` (the optimised control ``u_t``) and ``lagrange_multiplier``
    (``λ_t``, same shape as the action); rename with ``set_keys``. Nothing is written to the input.

    Returns a TensorDict with ``loss_gps`` (per pair under ``reduction="none"``) and detached diagnostics:
    ``constraint_violation`` (mean ``‖π_θ(x_t) − u_t‖``), ``constraint_violation_max``, ``lagrangian_term``
    and ``penalty_term`` (means).

    Examples:
        >>> from tensordict.nn import TensorDictModule
        >>> actor = TensorDictModule(torch.nn.Linear(3, 1), in_keys=["observation"], out_keys=["action"])
        >>> loss = GPSPolicyLoss(actor, rho=1.0)
        >>> td = TensorDict({"observation": torch.randn(8, 3), "action": torch.randn(8, 1),
        ...                  "lagrange_multiplier": torch.zeros(8, 1)}, [8])
        >>> loss(td)["loss_gps"].backward()
    """

    @dataclass
    class _AcceptedKeys:
        """Keys read by the loss.

        Attributes:
            action: the trajectory optimiser's control ``u_t``. Defaults to ``"action"``.
            lagrange_multiplier: the multiplier ``λ_t``. Defaults to ``"lagrange_multiplier"``.
        """

        action: NestedKey = "action"
        lagrange_multiplier: NestedKey = "lagrange_multiplier"

    default_keys = _AcceptedKeys
    actor_network: TensorDictModule
    actor_network_params: TensorDict
    target_actor_network_params: TensorDict

    def __init__(
        self,
        actor_network: TensorDictModule,
        *,
        rho: float = 1.0,
        reduction: Literal["none", "mean", "sum"] = "mean",
    ) -> None:
        super().__init__()
        if reduction not in ("none", "mean", "sum"):
            raise ValueError(f"reduction: expected 'none', 'mean' or 'sum', got {reduction!r}.")
        self.reduction = reduction
        self.rho = rho
        self.convert_to_functional(actor_network, "actor_network")
        self._out_key = actor_network.out_keys[0]

    @property
    def rho(self) -> float:
        return self._rho

    @rho.setter
    def rho(self, value: float) -> None:
        if not value > 0:
            raise ValueError(
                f"rho: expected a positive penalty weight, got {value}; with rho = 0 the Lagrangian is linear in the "
                "policy's output and has no minimiser."
            )
        self._rho = float(value)

    def _forward_value_estimator_keys(self, **kwargs) -> None:  # no value estimator
        pass

    @property
    def in_keys(self):
        return [*self.actor_network.in_keys, self.tensor_keys.action, self.tensor_keys.lagrange_multiplier]

    def forward(self, tensordict: TensorDictBase) -> TensorDict:
        for name in ("action", "lagrange_multiplier"):
            key = getattr(self.tensor_keys, name)
            if tensordict.get(key, None) is None:
                raise KeyError(
                    f"GPSPolicyLoss: the {name} key {key!r} is missing from the input (keys: "
                    f"{list(tensordict.keys(True, True))}). Rename it with loss.set_keys({name}=...)."
                )
        target = tensordict.get(self.tensor_keys.action)
        lam = tensordict.get(self.tensor_keys.lagrange_multiplier)
        if lam.shape != target.shape:
            raise ValueError(
                f"GPSPolicyLoss: lagrange_multiplier has shape {tuple(lam.shape)}, expected the action's "
                f"{tuple(target.shape)} (one multiplier per control dimension and step)."
            )
        inputs = tensordict.select(*self.actor_network.in_keys, strict=True).copy()
        batch = tensordict.batch_size
        with self.actor_network_params.to_module(self.actor_network):
            pred = self.actor_network(inputs).get(self._out_key)
        residual = (pred - target).reshape(*batch, -1)
        lagrangian = (lam.reshape(*batch, -1) * residual).sum(-1)
        penalty = 0.5 * self.rho * residual.pow(2).sum(-1)
        norm = residual.detach().norm(dim=-1)
        out = {
            "loss_gps": reduce_loss(lagrangian + penalty, self.reduction),
            "constraint_violation": norm.mean(),
            "constraint_violation_max": norm.max(),
            "lagrangian_term": lagrangian.detach().mean(),
            "penalty_term": penalty.detach().mean(),
        }
        return TensorDict(out, batch_size=[])
