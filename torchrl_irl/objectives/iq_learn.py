"""IQ-Learn's inverse soft-Q objective as a TorchRL :class:`~torchrl.objectives.LossModule`."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import torch
from tensordict import TensorDict, TensorDictBase, TensorDictParams
from tensordict.nn import TensorDictModuleBase
from tensordict.utils import NestedKey
from torchrl.objectives import LossModule

from torchrl_irl.modules import check_stochastic_actor, clamp_to_bounds
from torchrl_irl.torchrl_compat import reduce_loss

__all__ = ["IQLearnLoss"]

VALUE_LOSSES = ("value", "value_expert", "v0")
REGULARIZERS = ("expert", "all", "none")


class IQLearnLoss(LossModule):
    r"""Inverse soft-Q learning (IQ-Learn): one Q-function is both the reward and the soft-optimal policy.

    Garg, Chakraborty, Cundy, Song, Geist & Ermon (2021), "IQ-Learn: Inverse soft-Q Learning for Imitation",
    arXiv:2106.12142. With the inverse soft Bellman operator ``r_Q(s, a) = Q(s, a) − γ (1 − terminated) V(s')``
    the critic minimises (the paper's eq. 10 with the χ² divergence, written as a loss to lower)::

        loss_softq = −E_expert[ r_Q(s, a) ]                                     (expert rows)
        loss_value = E_ρ[ V(s) − γ (1 − terminated) V(s') ]                     ("value":        ρ = expert + agent)
                   | E_expert[ V(s) − γ (1 − terminated) V(s') ]                ("value_expert": offline)
                   | (1 − γ) E_expert[ V(s) ]                                   ("v0":           offline)
        loss_chi2  = 1 / (4 · regularizer_alpha) · E_rows[ r_Q(s, a)² ]         (rows: "expert" | "all")

    ``V(s)`` is the soft value of the policy that the Q-function defines:

    * discrete actions (no actor): ``V(s) = α logsumexp_a(Q(s, a) / α)``, the policy is ``softmax(Q / α)``
      (:func:`torchrl_irl.networks.soft_q_policy`);
    * continuous actions (a SAC-style actor ``π``): ``V(s) = E_{a~π}[Q(s, a) − α log π(a|s)]`` with one
      reparameterised sample, and the actor is trained by SAC's actor loss against the IQ critic, written out
      here rather than taken from :class:`~torchrl.objectives.SACLoss` (which would also build its own twin
      critics and value targets around ``("next", "reward")``, a key IQ-Learn has no use for)::

          loss_actor = E_rows[ α log π(ã|s) − Q(s, ã) ],   ã ~ π(·|s) (rsample)

    ``α`` (``alpha``) is the entropy temperature, fixed; ``regularizer_alpha`` is the paper's χ² weight (its
    code's ``method.alpha``). Sign conventions: ``r_Q`` is a *reward* (high = expert-like); every ``loss_*`` is to
    be minimised. Bootstrapping stops on ``("next", "terminated")`` only; a truncated transition bootstraps.
    ``V(s')`` comes from the target Q-network (``use_target_network=True``, moved by
    :class:`~torchrl.objectives.SoftUpdate`) without gradient, or from the live one with gradient. ``"v0"``
    averages ``V`` over the expert states as the authors' code does (a stand-in for the initial-state
    distribution). :meth:`recovered_reward` returns ``r_Q`` for any batch of transitions.

    Gradients: the critic terms reach the Q-network only (the actor's sample is detached there); ``loss_actor``
    reaches the actor only (the Q-parameters are detached there). One optimiser over both, or one each, is fine.

    Why the constructor takes eleven parameters: each is one of the paper's (or the authors' code's) switches,
    keyword-only, the way TorchRL's own losses take theirs (``SACLoss`` has more).

    Args:
        qvalue_network: discrete: reads observation keys and writes all actions' values under ``action_value``
            (shape ``[*, num_actions]``, :func:`torchrl_irl.networks.make_discrete_qvalue`); continuous: reads
            observation keys and ``action`` and writes ``state_action_value`` (``[*, 1]``,
            :func:`torchrl_irl.networks.make_qvalue`).
        actor_network: the SAC-style stochastic actor (continuous actions), or ``None`` (discrete soft-Q).

    Keyword Args:
        gamma: discount.
        alpha: entropy temperature ``α > 0``.
        value_loss: ``"value"`` (online: expert and agent rows), ``"value_expert"`` or ``"v0"`` (offline).
        regularizer: rows of the χ² term: ``"expert"``, ``"all"`` (expert and agent) or ``"none"``.
        regularizer_alpha: the χ² weight: the term is ``1/(4·regularizer_alpha)·E[r_Q²]``.
        use_target_network: ``V(s')`` from a target copy of the Q-network (no gradient).
        bc_coef: continuous actions only: adds ``loss_bc = −bc_coef · E_expert[log π(a_E|s)]`` to the actor's side
            (a behavioural-cloning term on the expert rows, as TD3+BC adds one to an offline actor; 0: none).
        action_bound_eps: expert actions on the tanh bounds are clamped to within ``action_bound_eps·(high − low)``
            of them for ``loss_bc`` (``log π`` is infinite on the bound) and counted (``clamped_fraction``).
        reduction: ``"none"``: per-row contributions over the concatenated ``[expert, agent]`` rows, scaled so
            that their mean is the objective (an expert-only term is ``N / N_expert`` on expert rows and 0 on agent
            rows); ``"mean"``: the objective; ``"sum"``: ``N ×`` the objective.

    Keys read (rename with :meth:`set_keys`): groups ``expert`` and, when present, ``agent`` (absent: offline);
    inside each, the networks' observation ``in_keys``, ``action`` (one-hot or index for discrete actions),
    and under ``next`` the same observation keys and ``terminated``. Never ``("next", "reward")``.
    The input is not modified.

    Returns a TensorDict with ``loss_softq``, ``loss_value``, ``loss_chi2`` (the critic's objective is their sum),
    ``loss_actor`` (continuous only), ``loss_bc`` (``bc_coef > 0`` only) and detached diagnostics:
    ``expert_reward`` / ``agent_reward`` (mean ``r_Q``), ``expert_q``, ``agent_q`` (the agent's only when an agent
    group is given), ``v0`` (mean ``V`` over expert states), ``entropy`` (continuous: ``−E log π``),
    ``expert_log_prob`` and ``clamped_fraction`` (``bc_coef > 0``).

    Examples:
        >>> import torch
        >>> from tensordict import TensorDict
        >>> from torchrl_irl.networks import make_discrete_qvalue
        >>> qnet = make_discrete_qvalue(2, 4, hidden_sizes=(16,))
        >>> loss = IQLearnLoss(qnet, gamma=0.99, alpha=0.01, value_loss="value_expert")
        >>> def batch(n):
        ...     return TensorDict({
        ...         "observation": torch.randn(n, 4), "action": torch.randint(2, (n,)),
        ...         "next": {"observation": torch.randn(n, 4), "terminated": torch.zeros(n, 1, dtype=torch.bool)},
        ...     }, [n])
        >>> out = loss(TensorDict(expert=batch(8)))
        >>> (out["loss_softq"] + out["loss_value"] + out["loss_chi2"]).backward()
    """

    @dataclass
    class _AcceptedKeys:
        """Keys read by the loss.

        Attributes:
            expert: the group of expert transitions. Defaults to ``"expert"``.
            agent: the group of agent transitions (optional). Defaults to ``"agent"``.
            action: the action taken, inside each group. Defaults to ``"action"``.
            next: the next-state group inside each group. Defaults to ``"next"``.
            terminated: the termination flag, inside each group. Defaults to ``("next", "terminated")``.
            action_value: the discrete Q-network's output. Defaults to ``"action_value"``.
            state_action_value: the continuous Q-network's output. Defaults to ``"state_action_value"``.
        """

        expert: NestedKey = "expert"
        agent: NestedKey = "agent"
        action: NestedKey = "action"
        next: NestedKey = "next"
        terminated: NestedKey = ("next", "terminated")
        action_value: NestedKey = "action_value"
        state_action_value: NestedKey = "state_action_value"

    default_keys = _AcceptedKeys
    tensor_keys: _AcceptedKeys
    qvalue_network: TensorDictModuleBase
    qvalue_network_params: TensorDictParams
    target_qvalue_network_params: TensorDictParams
    actor_network: TensorDictModuleBase
    actor_network_params: TensorDictParams
    target_actor_network_params: TensorDictParams

    def __init__(
        self,
        qvalue_network: TensorDictModuleBase,
        actor_network: TensorDictModuleBase | None = None,
        *,
        gamma: float = 0.99,
        alpha: float = 0.01,
        value_loss: Literal["value", "value_expert", "v0"] = "value_expert",
        regularizer: Literal["expert", "all", "none"] = "expert",
        regularizer_alpha: float = 0.5,
        use_target_network: bool = True,
        bc_coef: float = 0.0,
        action_bound_eps: float = 1e-6,
        reduction: Literal["none", "mean", "sum"] = "mean",
    ) -> None:
        super().__init__()
        if not 0.0 <= gamma < 1.0:
            raise ValueError(f"gamma: expected 0 <= gamma < 1, got {gamma}.")
        if not alpha > 0.0:
            raise ValueError(f"alpha: the entropy temperature must be > 0, got {alpha}.")
        if value_loss not in VALUE_LOSSES:
            raise ValueError(f"value_loss: expected one of {VALUE_LOSSES}, got {value_loss!r}.")
        if regularizer not in REGULARIZERS:
            raise ValueError(f"regularizer: expected one of {REGULARIZERS}, got {regularizer!r}.")
        if not regularizer_alpha > 0.0:
            raise ValueError(
                f"regularizer_alpha: expected > 0 (the χ² term is 1/(4·alpha)·r²), got {regularizer_alpha}."
            )
        if reduction not in ("none", "mean", "sum"):
            raise ValueError(f"reduction: expected 'none', 'mean' or 'sum', got {reduction!r}.")
        if bc_coef < 0.0 or (bc_coef > 0.0 and actor_network is None):
            raise ValueError(
                f"bc_coef: expected >= 0, and 0 without an actor (discrete soft-Q has no actor to clone into), got "
                f"{bc_coef} with actor_network={'set' if actor_network is not None else None}."
            )
        if actor_network is not None:
            check_stochastic_actor(actor_network, who="IQLearnLoss")
        self.gamma = float(gamma)
        self.alpha = float(alpha)
        self.value_loss = value_loss
        self.regularizer = regularizer
        self.regularizer_alpha = float(regularizer_alpha)
        self.use_target_network = bool(use_target_network)
        self.bc_coef = float(bc_coef)
        self.action_bound_eps = float(action_bound_eps)
        self.reduction = reduction
        self.discrete = actor_network is None
        self.convert_to_functional(qvalue_network, "qvalue_network", create_target_params=self.use_target_network)
        if actor_network is not None:
            self.convert_to_functional(actor_network, "actor_network")

    def _forward_value_estimator_keys(self, **kwargs) -> None:  # no value estimator: the targets are written out
        pass

    # ------------------------------------------------------------------------------------------------ keys
    def _obs_keys(self) -> list[NestedKey]:
        keys = [k for k in self.qvalue_network.in_keys if k != self.tensor_keys.action]
        if not self.discrete:
            keys += list(self.actor_network.in_keys)
        return list(dict.fromkeys(k if isinstance(k, str) else tuple(k) for k in keys))

    @property
    def in_keys(self) -> list[NestedKey]:
        obs = self._obs_keys()
        nxt = self.tensor_keys.next
        nxt = (nxt,) if isinstance(nxt, str) else tuple(nxt)
        return [*obs, self.tensor_keys.action, *[(*nxt, *((k,) if isinstance(k, str) else k)) for k in obs]]

    def _group(self, tensordict: TensorDictBase, key: NestedKey, required: bool) -> TensorDictBase | None:
        group = tensordict.get(key, None)
        if group is None:
            if required:
                raise KeyError(
                    f"IQLearnLoss: the group {key!r} is missing from the input (keys: {list(tensordict.keys())}); "
                    "pass TensorDict(expert=..., agent=...) or rename it with set_keys(expert=...)."
                )
            return None
        if group.batch_dims != 1:
            group = group.reshape(-1)
        missing = [k for k in [*self.in_keys, self.tensor_keys.terminated] if k not in group.keys(True)]
        if missing:
            raise KeyError(
                f"IQLearnLoss: group {key!r} lacks {missing} (has {sorted(map(str, group.keys(True, True)))}); "
                "expected the networks' observation keys, the action, and next/<observation keys>, next/terminated."
            )
        return group

    # ------------------------------------------------------------------------------------------------ values
    def _q_all(self, obs: TensorDictBase, params: TensorDictParams) -> torch.Tensor:
        """Discrete: ``Q(s, ·)``, ``[N, num_actions]``."""
        with params.to_module(self.qvalue_network):
            return self.qvalue_network(obs.copy()).get(self.tensor_keys.action_value)

    def _q_sa(self, obs: TensorDictBase, action: torch.Tensor, params: TensorDictParams) -> torch.Tensor:
        """Continuous: ``Q(s, a)``, ``[N]``."""
        inputs = obs.copy()
        inputs.set(self.tensor_keys.action, action)
        with params.to_module(self.qvalue_network):
            return self.qvalue_network(inputs).get(self.tensor_keys.state_action_value).reshape(-1)

    def _soft_value_discrete(self, q_all: torch.Tensor) -> torch.Tensor:
        return self.alpha * torch.logsumexp(q_all / self.alpha, dim=-1)

    def _sample(self, obs: TensorDictBase) -> tuple[torch.Tensor, torch.Tensor]:
        """Continuous: ``ã ~ π(·|s)`` (reparameterised) and ``log π(ã|s)`` ``[N]``, with the actor's graph."""
        with self.actor_network_params.to_module(self.actor_network):
            dist = self.actor_network.get_dist(obs.copy())
        action = dist.rsample()
        return action, dist.log_prob(action).reshape(-1)

    def _expert_log_prob(self, obs: TensorDictBase, actions: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """Continuous: ``log π(a_E|s)`` ``[N_expert]`` of the expert's actions (clamped off the tanh bounds), with
        the actor's graph, and the mask of the clamped rows."""
        with self.actor_network_params.to_module(self.actor_network):
            dist = self.actor_network.get_dist(obs.copy())
        action, clamped = clamp_to_bounds(dist, actions[: obs.shape[0]].detach(), obs.batch_size, self.action_bound_eps)
        return dist.log_prob(action).reshape(-1), clamped

    def _soft_value_continuous(self, obs: TensorDictBase, params: TensorDictParams) -> torch.Tensor:
        with torch.no_grad():  # the actor is a constant in the critic's terms
            action, log_prob = self._sample(obs)
        return self._q_sa(obs, action, params) - self.alpha * log_prob

    def _q_taken(self, obs: TensorDictBase, action: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """``(Q(s, a), V(s))`` under the live Q-network, both ``[N]``."""
        params = self.qvalue_network_params
        if self.discrete:
            q_all = self._q_all(obs, params)
            n = q_all.shape[-1]
            if action.shape[-1:] == (n,) and action.dim() == q_all.dim():  # one-hot
                index = action.argmax(-1)
            else:
                index = action.reshape(q_all.shape[:-1]).long()
            q = q_all.gather(-1, index.unsqueeze(-1)).squeeze(-1)
            return q, self._soft_value_discrete(q_all)
        return self._q_sa(obs, action, params), self._soft_value_continuous(obs, params)

    def _next_value(self, next_obs: TensorDictBase) -> torch.Tensor:
        """``V(s')`` ``[N]``: target network without gradient, or the live network with it."""
        if self.use_target_network:
            with torch.no_grad():
                params = self.target_qvalue_network_params
                if self.discrete:
                    return self._soft_value_discrete(self._q_all(next_obs, params))
                return self._soft_value_continuous(next_obs, params)
        params = self.qvalue_network_params
        if self.discrete:
            return self._soft_value_discrete(self._q_all(next_obs, params))
        return self._soft_value_continuous(next_obs, params)

    def _parts(self, rows: TensorDictBase) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor, TensorDictBase]:
        """``(Q(s, a), V(s), γ (1 − terminated) V(s'), observations)`` over ``rows``."""
        keys = self._obs_keys()
        obs = rows.select(*keys)
        next_obs = rows.get(self.tensor_keys.next).select(*keys)
        action = rows.get(self.tensor_keys.action).detach()
        q, v = self._q_taken(obs, action)
        not_terminated = (~rows.get(self.tensor_keys.terminated).reshape(-1).bool()).to(q.dtype)
        y = self.gamma * not_terminated * self._next_value(next_obs)
        return q, v, y, obs

    # ------------------------------------------------------------------------------------------------ API
    def recovered_reward(self, tensordict: TensorDictBase) -> torch.Tensor:
        """``r_Q(s, a) = Q(s, a) − γ (1 − terminated) V(s')`` for a batch of transitions (any batch shape).

        Uses the live Q-network for ``Q`` and ``V(s')`` (the reward the current Q-function implies, not the
        bootstrapping target), without gradient; ``tensordict`` holds one group's keys (observations, action,
        ``next``), not ``expert``/``agent``.
        """
        batch = tensordict.batch_size
        rows = tensordict.reshape(-1)
        keys = self._obs_keys()
        with torch.no_grad():
            q, _ = self._q_taken(rows.select(*keys), rows.get(self.tensor_keys.action))
            params = self.qvalue_network_params
            next_obs = rows.get(self.tensor_keys.next).select(*keys)
            if self.discrete:
                v_next = self._soft_value_discrete(self._q_all(next_obs, params))
            else:
                v_next = self._soft_value_continuous(next_obs, params)
            not_terminated = (~rows.get(self.tensor_keys.terminated).reshape(-1).bool()).to(q.dtype)
            return (q - self.gamma * not_terminated * v_next).reshape(batch)

    def forward(self, tensordict: TensorDictBase) -> TensorDict:
        expert = self._group(tensordict, self.tensor_keys.expert, required=True)
        agent = self._group(tensordict, self.tensor_keys.agent, required=False)
        n_expert = expert.shape[0]
        keys = [*self.in_keys, self.tensor_keys.terminated]
        if agent is not None:
            rows = torch.cat([expert.select(*keys), agent.select(*keys)], 0)
        else:
            rows = expert.select(*keys)
        n = rows.shape[0]
        q, v, y, obs = self._parts(rows)
        reward = q - y
        is_expert = torch.zeros(n, dtype=q.dtype, device=q.device)
        is_expert[:n_expert] = 1.0
        expert_weight = is_expert * (n / n_expert)  # mean over all rows of weight·x == mean over expert rows of x
        loss_softq = -expert_weight * reward
        if self.value_loss == "value":
            loss_value = v - y
        elif self.value_loss == "value_expert":
            loss_value = expert_weight * (v - y)
        else:
            loss_value = expert_weight * (1.0 - self.gamma) * v
        chi2 = reward.pow(2) / (4.0 * self.regularizer_alpha)
        if self.regularizer == "expert":
            loss_chi2 = expert_weight * chi2
        elif self.regularizer == "all":
            loss_chi2 = chi2
        else:
            loss_chi2 = torch.zeros_like(chi2)
        out: dict[str, torch.Tensor] = {
            "loss_softq": reduce_loss(loss_softq, self.reduction),
            "loss_value": reduce_loss(loss_value, self.reduction),
            "loss_chi2": reduce_loss(loss_chi2, self.reduction),
        }
        if not self.discrete:
            action, log_prob = self._sample(obs)
            q_pi = self._q_sa(obs, action, self.qvalue_network_params.detach())
            out["loss_actor"] = reduce_loss(self.alpha * log_prob - q_pi, self.reduction)
            out["entropy"] = -log_prob.detach().mean()
            if self.bc_coef > 0.0:
                expert_log_prob, clamped = self._expert_log_prob(obs[:n_expert], rows.get(self.tensor_keys.action))
                bc = torch.zeros_like(loss_softq)
                bc[:n_expert] = -self.bc_coef * expert_log_prob
                out["loss_bc"] = reduce_loss(expert_weight * bc, self.reduction)
                out["expert_log_prob"] = expert_log_prob.detach().mean()
                out["clamped_fraction"] = clamped.float().mean()
        r, q = reward.detach(), q.detach()
        out["expert_reward"], out["expert_q"] = r[:n_expert].mean(), q[:n_expert].mean()
        if agent is not None:  # offline: no agent diagnostics at all (never a NaN placeholder)
            out["agent_reward"], out["agent_q"] = r[n_expert:].mean(), q[n_expert:].mean()
        out["v0"] = v.detach()[:n_expert].mean()
        return TensorDict(out, batch_size=[])
