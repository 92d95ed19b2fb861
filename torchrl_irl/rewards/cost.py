"""Guided Cost Learning's cost network ``c_θ(x, u)`` and the reward view ``r = −c`` the policy optimiser reads.

Finn, Levine & Abbeel (2016), "Guided Cost Learning: Deep Inverse Optimal Control via Policy Optimization",
arXiv:1603.00448. The cost is learned by :class:`~torchrl_irl.objectives.gcl.GCLCostLoss`; the sampler is
trained by ordinary RL on the reward ``−c`` written by
:class:`~torchrl_irl.rewards.transform.LearnedReward` over a :class:`CostReward` (``form="f"``).

Two pieces, both TensorDict modules:

* :class:`CostNetwork` writes the per-step cost ``c_θ(x_t, u_t)`` (``[*batch, 1]``, key ``"cost"``). Steps
  flagged ``absorbing`` (the padding of a trajectory after a termination, see
  :mod:`torchrl_irl.data.trajectories`) get the learned scalar ``absorbing_cost`` instead.
* :class:`CostReward` is the reward view for :class:`~torchrl_irl.rewards.transform.LearnedReward`:
  ``r_t = −c_θ(x_t, u_t) − α·log π(u_t|x_t)`` (the entropy-regularised RL reward of GCL's sampler update), plus,
  on a terminating transition, the discounted cost of the absorbing steps the episode no longer visits.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Literal

import torch
import torch.nn.functional as F
from tensordict import TensorDictBase
from tensordict.nn import TensorDictModuleBase
from tensordict.utils import NestedKey
from torch import nn
from torchrl.modules import MLP

from torchrl_irl.rewards.absorbing import discounted_sum
from torchrl_irl.rewards.networks import ConcatMLP, activation_class

__all__ = ["COST_KEY", "GCL_REWARD_KEY", "GCL_TAIL_KEY", "CostNetwork", "CostReward"]

#: Default key of the per-step cost written by :class:`CostNetwork`. High = bad (the expert has low cost).
COST_KEY = "cost"
#: Default key of the reward written by :class:`CostReward` (read by ``LearnedReward(form="f", in_key=...)``).
GCL_REWARD_KEY = "reward_gcl"
#: Default key of the discounted absorbing-step count :class:`CostReward` writes on terminating transitions.
GCL_TAIL_KEY = "reward_gcl_absorbing_tail"


def _key(key: NestedKey) -> NestedKey:
    return key if isinstance(key, str) else tuple(key)


class CostNetwork(TensorDictModuleBase):
    r"""The per-step cost ``c_θ(x_t, u_t)`` of Guided Cost Learning, as a TensorDict module.

    Why 12 parameters: a network's options are its constructor's keyword arguments, as TorchRL's modules take theirs.

    Finn, Levine & Abbeel (2016), arXiv:1603.00448. Two heads:

    * ``head="mlp"``: ``c = MLP([x, u])`` (or ``MLP(x)`` for ``inputs="state"``), unconstrained;
    * ``head="quadratic"``: the paper's form ``c = ‖A·y(x) + b‖² + w_u·‖u‖²`` with learned features
      ``y(x)`` (an MLP whose last linear layer is ``A, b``) and a learned ``w_u = softplus(ρ) ≥ 0``; the cost is
      non-negative. With ``inputs="state"`` the torque term is dropped.

    A trajectory's cost is the sum of its per-step costs, ``c_θ(τ) = Σ_t c_θ(x_t, u_t)``
    (:class:`~torchrl_irl.objectives.gcl.GCLCostLoss`). Steps where ``absorbing_key`` is true are the padding of
    a terminated trajectory up to the horizon; their cost is the learned scalar ``absorbing_cost`` whatever the
    observation there. ``absorbing_key`` is optional in the input (absent = no absorbing step), so the same
    module runs on collector batches, demos and padded trajectories.

    Args:
        observation_dim: size of the observation vector.
        action_dim: size of the action vector (continuous or one-hot); for integer-index actions pass
            ``num_discrete_actions``. Required unless ``inputs="state"``.

    Keyword Args:
        inputs: ``"state_action"`` (``c(x, u)``, default) or ``"state"`` (``c(x)``, as the paper's regularisers
            are written).
        head: ``"mlp"`` (default) or ``"quadratic"`` (above).
        num_discrete_actions: number of actions when ``action`` holds integer indices (one-hot encoded inside).
        hidden_sizes: hidden widths. Default ``(64, 64)``.
        feature_dim: size of ``y(x)`` for ``head="quadratic"``. Default 16.
        activation: hidden activation. Default ``"tanh"``.
        observation_key: observation read (``"observation_norm"`` to share the env's frozen normalisation).
        action_key: action read.
        absorbing_key: optional per-step flag of absorbing (post-termination padding) steps.
        out_key: key written. Default ``"cost"``.

    Keys read: ``observation_key`` (+ ``action_key``), and ``absorbing_key`` if present. Keys written:
    ``out_key`` (``[*batch, 1]``).

    Examples:
        >>> import torch
        >>> from tensordict import TensorDict
        >>> cost = CostNetwork(3, 1, hidden_sizes=(16,))
        >>> td = TensorDict({"observation": torch.randn(4, 200, 3), "action": torch.randn(4, 200, 1)}, [4, 200])
        >>> cost(td)["cost"].shape
        torch.Size([4, 200, 1])
        >>> td["absorbing"] = torch.zeros(4, 200, dtype=torch.bool)
        >>> td["absorbing"][:, 150:] = True  # terminated after 150 steps
        >>> bool((cost(td)["cost"][:, 150:] == cost.absorbing_cost).all())
        True
    """

    def __init__(
        self,
        observation_dim: int,
        action_dim: int | None = None,
        *,
        inputs: Literal["state_action", "state"] = "state_action",
        head: Literal["mlp", "quadratic"] = "mlp",
        num_discrete_actions: int | None = None,
        hidden_sizes: Sequence[int] = (64, 64),
        feature_dim: int = 16,
        activation: Literal["relu", "tanh", "elu", "silu"] = "tanh",
        observation_key: NestedKey = "observation",
        action_key: NestedKey = "action",
        absorbing_key: NestedKey = "absorbing",
        out_key: NestedKey = COST_KEY,
    ) -> None:
        super().__init__()
        if inputs not in ("state_action", "state"):
            raise ValueError(f"inputs: expected 'state_action' or 'state', got {inputs!r}.")
        if head not in ("mlp", "quadratic"):
            raise ValueError(f"head: expected 'mlp' or 'quadratic', got {head!r}.")
        uses_action = inputs == "state_action"
        if uses_action and action_dim is None and num_discrete_actions is None:
            raise ValueError(
                "CostNetwork: inputs='state_action' needs action_dim (continuous or one-hot actions) or "
                "num_discrete_actions (integer-index actions), got neither. Pass one, or use inputs='state'."
            )
        if head == "quadratic" and feature_dim < 1:
            raise ValueError(f"feature_dim: expected >= 1 for head='quadratic', got {feature_dim}.")
        self.inputs = inputs
        self.head = head
        self.observation_key = _key(observation_key)
        self.action_key = _key(action_key)
        self.absorbing_key = _key(absorbing_key)
        self.out_key = _key(out_key)
        self.num_discrete_actions = num_discrete_actions
        act_dim = num_discrete_actions or action_dim
        if head == "mlp":
            dims = [observation_dim, act_dim] if uses_action else [observation_dim]
            classes = [None, num_discrete_actions] if uses_action else [None]
            self.net = ConcatMLP(dims, num_classes=classes, hidden_sizes=hidden_sizes, activation=activation)
        else:
            self.features = MLP(
                in_features=observation_dim,
                out_features=feature_dim,
                num_cells=list(hidden_sizes),
                activation_class=activation_class(activation),
            )
            # w_u = softplus(ρ); ρ = −2 gives w_u ≈ 0.13 at initialisation.
            self.action_weight_raw = nn.Parameter(torch.tensor(-2.0)) if uses_action else None
        #: Learned cost of one absorbing (post-termination) step.
        self.absorbing_cost = nn.Parameter(torch.zeros(()))
        self.in_keys = [self.observation_key, self.action_key] if uses_action else [self.observation_key]
        self.out_keys = [self.out_key]

    @property
    def action_weight(self) -> torch.Tensor | None:
        """``w_u`` of the quadratic head (``None`` otherwise)."""
        if self.head != "quadratic" or self.action_weight_raw is None:
            return None
        return F.softplus(self.action_weight_raw)

    def _action_features(self, action: torch.Tensor, batch_ndim: int) -> torch.Tensor:
        if self.num_discrete_actions is not None:
            idx = action.long()
            if idx.ndim == batch_ndim + 1:
                idx = idx.squeeze(-1)
            return F.one_hot(idx, self.num_discrete_actions).to(self.absorbing_cost.dtype)
        return action.to(self.absorbing_cost.dtype)

    def step_cost(self, observation: torch.Tensor, action: torch.Tensor | None = None) -> torch.Tensor:
        """``c_θ(x, u)`` on plain tensors ``[*batch, obs_dim]`` (+ ``[*batch, act]``), shape ``[*batch, 1]``."""
        uses_action = self.inputs == "state_action"
        if uses_action and action is None:
            raise ValueError(f"CostNetwork.step_cost: inputs='state_action' needs the action ({self.action_key!r}).")
        if self.head == "mlp":
            return self.net(observation, action) if uses_action else self.net(observation)
        y = self.features(observation.to(self.absorbing_cost.dtype))
        cost = y.pow(2).sum(-1, keepdim=True)
        if uses_action:
            u = self._action_features(action, observation.ndim - 1)
            cost = cost + self.action_weight * u.pow(2).sum(-1, keepdim=True)
        return cost

    def forward(self, tensordict: TensorDictBase) -> TensorDictBase:
        missing = [k for k in self.in_keys if k not in tensordict.keys(True)]
        if missing:
            raise KeyError(
                f"CostNetwork: {missing} missing from the input (keys: {sorted(map(str, tensordict.keys(True, True)))})."
                " Normalise demos and agent data with the same ObsNormStats (observation_norm), or build the network "
                "with the observation_key/action_key your data has."
            )
        obs = tensordict.get(self.observation_key)
        action = tensordict.get(self.action_key) if self.inputs == "state_action" else None
        cost = self.step_cost(obs, action)
        absorbing = tensordict.get(self.absorbing_key, None)
        if absorbing is not None:
            absorbing = absorbing.reshape(cost.shape).bool()
            # torch.where, not a product: a huge cost predicted at a padded (zero) observation must not leak.
            cost = torch.where(absorbing, self.absorbing_cost.to(cost.dtype).expand_as(cost), cost)
        tensordict.set(self.out_key, cost)
        return tensordict


class CostReward(TensorDictModuleBase):
    r"""The sampler's reward ``r = −c_θ(x, u) − α·log π(u|x)`` from a :class:`CostNetwork`, for ``LearnedReward``.

    GCL's sampler update (Finn, Levine & Abbeel, 2016, arXiv:1603.00448; Algorithm 1, line 6) is
    entropy-regularised RL on the learned cost: ``q_{k+1} = argmax_q E_q[−c_θ(τ)] + α·H(q)``. For ``α = 1`` its
    optimum is the MaxEnt trajectory distribution ``p_θ(τ) ∝ exp(−c_θ(τ))`` whose partition function the cost
    loss estimates (then the importance weights are uniform). The entropy term is written into the reward as
    ``−α·log π(u|x)`` from the log-probability the collecting policy recorded (``log_prob_key``); this is the
    current policy's as long as the batch is relabelled before the policy update, as the trainers do.

    Terminations (variable horizons): the cost loss completes a trajectory that terminates after ``L`` steps
    with ``H − L`` absorbing steps of cost ``c_abs`` (``CostNetwork.absorbing_cost``). For the RL return to
    optimise the same quantity, a terminating transition also pays the discounted cost of those steps,
    ``−c_abs·Σ_{k=1}^{H−L} γ^k`` (``horizon`` and ``discount`` given; ``L`` read from ``("next", "step_count")``).
    Time-limit truncations pay nothing: the horizon is not an event. With ``horizon`` the view also writes the
    discounted count ``Σ_{k=1}^{H−L} γ^k`` under ``tail_key`` (0 on every other transition) and names it in
    :attr:`absorbing_tail_key`, with the per-step reward of an absorbing step in :attr:`absorbing_reward`
    (``−c_abs``; an absorbing step has no action, hence no entropy term): a ``LearnedReward`` that normalises
    splits the tail off, normalises the real step and the absorbing steps each as one step (``(r − μ)/σ``), and
    keeps the tail out of its statistics. Normalising the sum instead would shift the real steps by ``−μ`` and not
    the absorbing ones: a bias towards dying when ``μ > 0`` (towards surviving when ``μ < 0``).

    Wrap it in :class:`~torchrl_irl.rewards.transform.LearnedReward` with ``form="f"`` and
    ``in_key=GCL_REWARD_KEY``. The cost network is held as a submodule (shared, not copied): cost updates are
    seen at once.

    Args:
        cost_network: the :class:`CostNetwork` (or any module writing ``cost_key`` ``[*batch, 1]``).

    Keyword Args:
        entropy_weight: ``α ≥ 0``. Default 0 (plain ``−c``).
        horizon: ``H``, to price the absorbing steps of a terminated episode; ``None`` (default) ignores them.
        discount: ``γ`` of the policy optimiser (with ``horizon``).
        cost_key: where the cost network writes. Default ``"cost"``.
        log_prob_key: recorded ``log π(u|x)`` (with ``entropy_weight > 0``). Default ``"action_log_prob"``.
        terminated_key, step_count_key: read with ``horizon`` on terminated transitions.
        out_key: key written. Default ``"reward_gcl"``.
        tail_key: with ``horizon``: where the discounted count of the absorbing steps is written. Default
            ``"reward_gcl_absorbing_tail"``.

    Examples:
        >>> import torch
        >>> from tensordict import TensorDict
        >>> from torchrl_irl.rewards.transform import LearnedReward
        >>> cost = CostNetwork(3, 1, hidden_sizes=(16,))
        >>> reward = LearnedReward(CostReward(cost), form="f", in_key=GCL_REWARD_KEY)
        >>> td = TensorDict({"observation": torch.randn(5, 3), "action": torch.randn(5, 1),
        ...                  "next": {"reward": torch.zeros(5, 1)}}, [5])
        >>> out = reward(td)
        >>> torch.allclose(out["next", "reward"], -cost(td.copy())["cost"])
        True
    """

    def __init__(
        self,
        cost_network: TensorDictModuleBase,
        *,
        entropy_weight: float = 0.0,
        horizon: int | None = None,
        discount: float = 0.99,
        cost_key: NestedKey = COST_KEY,
        log_prob_key: NestedKey = "action_log_prob",
        terminated_key: NestedKey = ("next", "terminated"),
        step_count_key: NestedKey = ("next", "step_count"),
        out_key: NestedKey = GCL_REWARD_KEY,
        tail_key: NestedKey = GCL_TAIL_KEY,
    ) -> None:
        super().__init__()
        if not isinstance(cost_network, TensorDictModuleBase):
            raise TypeError(
                f"cost_network: expected a TensorDictModule writing {cost_key!r}, got {type(cost_network).__name__}. "
                "Use torchrl_irl.rewards.cost.CostNetwork."
            )
        if entropy_weight < 0:
            raise ValueError(f"entropy_weight: expected α >= 0 (0 disables the entropy term), got {entropy_weight}.")
        if horizon is not None and horizon < 1:
            raise ValueError(f"horizon: expected a positive episode length or None, got {horizon}.")
        if not 0.0 <= discount <= 1.0:
            raise ValueError(f"discount: expected 0 <= discount <= 1, got {discount}.")
        if horizon is not None and not hasattr(cost_network, "absorbing_cost"):
            raise ValueError(
                "horizon: pricing absorbing steps needs cost_network.absorbing_cost (a CostNetwork); pass horizon=None."
            )
        self.cost_network = cost_network
        self.entropy_weight = float(entropy_weight)
        self.horizon = horizon
        self.discount = float(discount)
        self.cost_key = _key(cost_key)
        self.log_prob_key = _key(log_prob_key)
        self.terminated_key = _key(terminated_key)
        self.step_count_key = _key(step_count_key)
        self.out_key = _key(out_key)
        self.tail_key = _key(tail_key)
        keys = [_key(k) for k in cost_network.in_keys]
        if self.entropy_weight > 0:
            keys.append(self.log_prob_key)
        if horizon is not None:
            keys += [self.terminated_key, self.step_count_key]
        self.in_keys = list(dict.fromkeys(keys))
        self.out_keys = [self.out_key] + ([self.tail_key] if horizon is not None else [])

    @property
    def absorbing_tail_key(self) -> NestedKey | None:
        """Where the discounted absorbing-step count of a terminating transition is written (``None`` without
        ``horizon``): the part of ``out_key`` that :attr:`absorbing_reward` prices."""
        return self.tail_key if self.horizon is not None else None

    @property
    def absorbing_reward(self) -> torch.Tensor:
        """The reward of one absorbing step, ``−c_abs`` (a detached scalar)."""
        return -self.cost_network.absorbing_cost.detach()

    def absorbing_tail(self, steps_done: torch.Tensor) -> torch.Tensor:
        """``Σ_{k=1}^{H−L} γ^k`` for episodes that terminated after ``L = steps_done`` steps (0 when ``L ≥ H``)."""
        return discounted_sum((self.horizon - steps_done.to(torch.float64)).clamp_min(0.0), self.discount)

    def forward(self, tensordict: TensorDictBase) -> TensorDictBase:
        cost_in = tensordict.select(*self.cost_network.in_keys)
        cost = self.cost_network(cost_in).get(self.cost_key)
        reward = -cost
        if self.entropy_weight > 0:
            log_prob = tensordict.get(self.log_prob_key, None)
            if log_prob is None:
                raise KeyError(
                    f"CostReward: entropy_weight={self.entropy_weight} needs the recorded log π(u|x) under "
                    f"{self.log_prob_key!r}; collect with a probabilistic actor that writes it (make_actor does), or "
                    "set entropy_weight=0."
                )
            reward = reward - self.entropy_weight * log_prob.reshape(reward.shape).to(reward.dtype)
        if self.horizon is not None:
            terminated = tensordict.get(self.terminated_key).reshape(reward.shape).bool()
            tail = torch.zeros_like(reward)
            if terminated.any():
                steps = tensordict.get(self.step_count_key).reshape(reward.shape)
                tail = torch.where(terminated, self.absorbing_tail(steps).to(reward.dtype), tail)
                reward = reward - self.cost_network.absorbing_cost.to(reward.dtype) * tail
            tensordict.set(self.tail_key, tail)
        tensordict.set(self.out_key, reward)
        return tensordict
