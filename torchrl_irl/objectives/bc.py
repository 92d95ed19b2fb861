"""Behavioural cloning as a TorchRL :class:`~torchrl.objectives.LossModule`."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import torch
from tensordict import TensorDict, TensorDictBase
from tensordict.nn import ProbabilisticTensorDictSequential, TensorDictModule
from tensordict.utils import NestedKey
from torchrl.objectives import LossModule

from torchrl_irl.torchrl_compat import reduce_loss

__all__ = ["BehaviorCloningLoss"]


class BehaviorCloningLoss(LossModule):
    """Behavioural cloning: fit a policy to expert (observation, action) pairs.

    Three losses, chosen by ``loss_type``:

    * ``"nll"`` (stochastic continuous policy): ``-log π(a_E|s)`` with an entropy bonus and an L2 weight
      penalty, as imitation's BC does (Pomerleau 1988; ``imitation.algorithms.bc``)::

          L = -E[log π(a_E|s)] - entropy_coeff · H[π(·|s)] + l2_coeff · ½ Σ ||θ||²

      Expert actions on a tanh bound make ``log π`` infinite: they are clamped to within
      ``action_bound_eps`` (relative) of the bound and counted (``clamped_fraction``).
    * ``"cross_entropy"`` (discrete policy): the same with a categorical ``π`` (index or one-hot actions).
    * ``"mse"`` (deterministic): ``||μ(s) - a_E||²`` on the policy's deterministic action (the mode of a
      stochastic actor, or the output of a deterministic ``TensorDictModule``).

    ``"auto"`` picks ``cross_entropy`` for integer actions, else ``nll`` for a probabilistic actor, else
    ``mse``.

    Why not TorchRL's ``BCLoss``: it has no entropy bonus or weight penalty, no protection against expert
    actions on a tanh bound (infinite NLL), and its deterministic path writes the prediction over the expert
    action key; this loss keeps the expert action untouched and reads the prediction from a copy.

    Args:
        actor_network: the policy (a ``ProbabilisticActor`` for ``nll``/``cross_entropy``).

    Keyword Args:
        loss_type: ``"auto" | "nll" | "cross_entropy" | "mse"``.
        entropy_coeff: weight of the entropy bonus (``nll``/``cross_entropy``). Default 1e-3 (imitation).
        l2_coeff: weight of ½‖θ‖² over the actor's parameters. Default 0.
        action_bound_eps: relative distance to the bounds expert actions are clamped to (``nll`` only).
        reduction: ``"mean" | "sum" | "none"``.

    Keys read: the actor's ``in_keys`` and ``action`` (the expert action; rename with ``set_keys``).

    Returns a TensorDict with ``loss_bc`` (per sample under ``reduction="none"``), ``loss_entropy``,
    ``loss_l2`` and detached diagnostics ``log_prob``, ``entropy``, ``clamped_fraction``, ``action_mse``
    (continuous) or ``accuracy`` (discrete).

    Examples:
        >>> import torch
        >>> from tensordict import TensorDict
        >>> from torchrl_irl.envs import make_env
        >>> from torchrl_irl.networks import make_actor
        >>> env = make_env("Pendulum-v1")
        >>> actor = make_actor(env.action_spec, 3, hidden_sizes=(32, 32))
        >>> loss = BehaviorCloningLoss(actor)
        >>> td = TensorDict({"observation": torch.randn(8, 3), "action": torch.rand(8, 1) * 4 - 2}, [8])
        >>> out = loss(td)
        >>> (out["loss_bc"] + out["loss_entropy"] + out["loss_l2"]).backward()
    """

    @dataclass
    class _AcceptedKeys:
        """Keys read by the loss.

        Attributes:
            action: the expert action. Defaults to ``"action"``.
        """

        action: NestedKey = "action"

    default_keys = _AcceptedKeys
    actor_network: TensorDictModule
    actor_network_params: TensorDict
    target_actor_network_params: TensorDict

    def __init__(
        self,
        actor_network: TensorDictModule,
        *,
        loss_type: Literal["auto", "nll", "cross_entropy", "mse"] = "auto",
        entropy_coeff: float = 1e-3,
        l2_coeff: float = 0.0,
        action_bound_eps: float = 1e-6,
        reduction: Literal["none", "mean", "sum"] = "mean",
    ) -> None:
        super().__init__()
        if loss_type not in ("auto", "nll", "cross_entropy", "mse"):
            raise ValueError(f"loss_type: expected 'auto', 'nll', 'cross_entropy' or 'mse', got {loss_type!r}.")
        if reduction not in ("none", "mean", "sum"):
            raise ValueError(f"reduction: expected 'none', 'mean' or 'sum', got {reduction!r}.")
        probabilistic = isinstance(actor_network, ProbabilisticTensorDictSequential) or hasattr(
            actor_network, "get_dist"
        )
        if loss_type in ("nll", "cross_entropy") and not probabilistic:
            raise ValueError(
                f"loss_type={loss_type!r} needs a probabilistic actor (with get_dist), got "
                f"{type(actor_network).__name__}. Use loss_type='mse' for a deterministic policy."
            )
        self._probabilistic = probabilistic
        self.loss_type = loss_type
        self.entropy_coeff = float(entropy_coeff)
        self.l2_coeff = float(l2_coeff)
        self.action_bound_eps = float(action_bound_eps)
        self.reduction = reduction
        self.convert_to_functional(actor_network, "actor_network")
        spec = getattr(actor_network, "spec", None)
        low = high = None
        if spec is not None and "action" in getattr(spec, "keys", lambda: [])():
            spec = spec["action"]
        if spec is not None and getattr(spec, "space", None) is not None and hasattr(spec.space, "low"):
            low, high = spec.space.low.clone(), spec.space.high.clone()
        self.register_buffer("_low", low)
        self.register_buffer("_high", high)

    def _forward_value_estimator_keys(self, **kwargs) -> None:  # no value estimator
        pass

    @property
    def in_keys(self):
        return [*self.actor_network.in_keys, self.tensor_keys.action]

    def _resolve_type(self, expert_action: torch.Tensor) -> str:
        if self.loss_type != "auto":
            return self.loss_type
        if not expert_action.is_floating_point():
            return "cross_entropy"
        return "nll" if self._probabilistic else "mse"

    def forward(self, tensordict: TensorDictBase) -> TensorDict:
        expert_action = tensordict.get(self.tensor_keys.action, None)
        if expert_action is None:
            raise KeyError(
                f"BehaviorCloningLoss: the expert action key {self.tensor_keys.action!r} is missing from the input "
                f"(keys: {list(tensordict.keys(True, True))}). Rename it with loss.set_keys(action=...)."
            )
        # The expert action is a target: no gradient may flow back into whatever produced it (e.g. an expert net).
        expert_action = expert_action.detach()
        loss_type = self._resolve_type(expert_action)
        inputs = tensordict.select(*self.actor_network.in_keys, strict=True).copy()
        batch = tensordict.batch_size
        out: dict[str, torch.Tensor] = {}
        with self.actor_network_params.to_module(self.actor_network):
            if loss_type == "mse":
                if self._probabilistic:
                    dist = self.actor_network.get_dist(inputs)
                    pred = dist.deterministic_sample
                else:
                    pred = self.actor_network(inputs).get("action")
                per_sample = (pred - expert_action).pow(2).reshape(*batch, -1).sum(-1)
                entropy = torch.zeros(batch, device=per_sample.device)
                loss_bc = per_sample
                out["action_mse"] = per_sample.detach().mean()
            else:
                dist = self.actor_network.get_dist(inputs)
                if loss_type == "cross_entropy":
                    log_prob = dist.log_prob(expert_action)
                    entropy = dist.entropy()
                    logits = getattr(dist, "logits", None)
                    if logits is not None:
                        chosen = expert_action.argmax(-1) if expert_action.shape == logits.shape else expert_action
                        out["accuracy"] = (logits.argmax(-1) == chosen.reshape(logits.shape[:-1])).float().mean()
                else:
                    a = expert_action
                    if self._low is not None:
                        margin = self.action_bound_eps * (self._high - self._low)
                        lo, hi = self._low + margin, self._high - margin
                        clamped = (a < lo) | (a > hi)
                        out["clamped_fraction"] = clamped.float().mean()
                        a = torch.maximum(torch.minimum(a, hi), lo)
                    log_prob = dist.log_prob(a)
                    # TanhNormal has no closed-form entropy: one reparameterised sample estimates it.
                    try:
                        entropy = dist.entropy()
                    except NotImplementedError:
                        entropy = -dist.log_prob(dist.rsample())
                    sq = (dist.deterministic_sample - expert_action).pow(2).reshape(*batch, -1).sum(-1)
                    out["action_mse"] = sq.mean().detach()
                log_prob = log_prob.reshape(batch)
                entropy = entropy.reshape(batch)
                loss_bc = -log_prob
                out["log_prob"] = log_prob.detach().mean()
            out["entropy"] = entropy.detach().mean()
            l2 = sum(p.pow(2).sum() for p in self.actor_network_params.values(True, True)) * 0.5
        out["loss_bc"] = reduce_loss(loss_bc, self.reduction)
        out["loss_entropy"] = reduce_loss(-self.entropy_coeff * entropy, self.reduction)
        out["loss_l2"] = self.l2_coeff * l2
        return TensorDict(out, batch_size=[])
