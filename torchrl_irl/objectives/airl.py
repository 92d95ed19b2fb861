"""AIRL's discriminator loss as a TorchRL :class:`~torchrl.objectives.LossModule`, working on logits."""

from __future__ import annotations

import logging
from dataclasses import dataclass
from typing import Literal

import torch
from tensordict import TensorDictBase, TensorDictParams
from tensordict.nn import TensorDictModule, TensorDictModuleBase
from tensordict.utils import NestedKey

from torchrl_irl.modules import check_stochastic_actor, policy_log_prob
from torchrl_irl.objectives.gail import AdversarialDiscriminatorLoss

logger = logging.getLogger(__name__)

__all__ = ["AIRLDiscriminatorLoss"]


class AIRLDiscriminatorLoss(AdversarialDiscriminatorLoss):
    r"""AIRL's discriminator loss: a logistic classifier whose logit is ``f(s, a, s') − log π(a|s)``.

    Why 13 parameters: TorchRL's convention for a loss, every option a keyword argument of the constructor (configs mirror them).

    Fu, Luo & Levine (2018), "Learning Robust Rewards with Adversarial Inverse Reinforcement Learning",
    arXiv:1710.11248. The discriminator has the structure of the optimal GAN discriminator (Finn, Christiano
    et al., 2016, arXiv:1611.03852)::

        D(s, a, s') = exp f(s, a, s') / (exp f(s, a, s') + π(a|s))
        logit D     = f(s, a, s') − log π(a|s)                         (high = expert)
        f(s, a, s') = g(s[, a]) + γ·(1 − terminated)·h(s') − h(s)      (AIRLRewardNet)

        loss_discriminator = ½ E_expert[softplus(−logit)] + ½ E_agent[softplus(logit)]

    ``log π`` is the *current* policy's log-probability, recomputed by the actor for expert and agent
    transitions alike (not the log-probability stored at collection time) and treated as a constant: no
    gradient reaches the policy. Expert actions on a tanh bound are clamped to within
    ``action_bound_eps`` of it and counted (``expert_clamped_fraction``). A deterministic policy is refused at
    construction. Gradient penalty and entropy bonus are as in :class:`GAILDiscriminatorLoss`; the penalty
    differentiates ``f`` (the learned part of the logit).

    Rows flagged by ``no_policy_key`` (DAC's absorbing state, :mod:`torchrl_irl.trainers.dac_data`) are states the
    policy never acts in: their one action has probability 1, so ``log π := 0`` there and the logit is ``f``.

    Args:
        reward_network: writes ``f`` under ``reward_f``, e.g.
            :class:`~torchrl_irl.rewards.networks.AIRLRewardNet` (its parameters are the ones trained).
        actor_network: the current policy, probabilistic (``get_dist``); used without gradient and not
            registered as a submodule (its weights belong to the policy loss, not to this one).

    Keyword Args:
        action_bound_eps: relative distance to the tanh bounds actions are clamped to. Default 1e-6.
        no_policy_key: a bool ``[*, 1]`` key (read on both sides) marking rows without a policy decision
            (absorbing states): ``log π = 0`` there. Default ``None`` (every row is the policy's).
        expert_batch_size, agent_batch_size, sample_with_replacement, gradient_penalty_coeff, entropy_coeff,
        generator, reduction, penalty_skip_key, penalty_indicator_key: as in :class:`GAILDiscriminatorLoss`.

    Keys read (rename with :meth:`set_keys`): groups ``expert`` and ``agent``; inside each, the reward
    network's and the actor's ``in_keys``, ``action`` and, if present, ``("collector", "mask")``; ``reward``
    (default ``"reward_f"``) from the reward network's output. Never ``("next", "reward")``. The input is not
    modified.

    Returns a TensorDict with ``loss_discriminator`` (+ ``loss_gradient_penalty``, ``loss_entropy``) and the
    diagnostics of :class:`GAILDiscriminatorLoss` plus ``expert_log_prob``, ``agent_log_prob`` (mean
    ``log π``), ``expert_clamped_fraction``, ``agent_clamped_fraction``, ``expert_reward_f_mean``,
    ``agent_reward_f_mean``.

    Examples:
        >>> import torch
        >>> from tensordict import TensorDict
        >>> from torchrl_irl.envs import make_env
        >>> from torchrl_irl.networks import make_actor
        >>> from torchrl_irl.rewards.networks import AIRLRewardNet
        >>> actor = make_actor(make_env("Pendulum-v1").action_spec, 3, hidden_sizes=(16,))
        >>> reward = AIRLRewardNet(3, 1, discount=0.99, g_hidden_sizes=(16,), h_hidden_sizes=(16,))
        >>> loss = AIRLDiscriminatorLoss(reward, actor, expert_batch_size=8, agent_batch_size=8)
        >>> def batch(n):
        ...     return TensorDict({
        ...         "observation": torch.randn(n, 3), "action": torch.rand(n, 1) * 4 - 2,
        ...         "next": {"observation": torch.randn(n, 3), "terminated": torch.zeros(n, 1, dtype=torch.bool)},
        ...     }, [n])
        >>> out = loss(TensorDict(expert=batch(50), agent=batch(20)))
        >>> out["loss_discriminator"].backward()
    """

    @dataclass
    class _AcceptedKeys:
        """Keys read by the loss.

        Attributes:
            expert: the group holding the expert transitions. Defaults to ``"expert"``.
            agent: the group holding the agent transitions. Defaults to ``"agent"``.
            reward: the reward network's output ``f``. Defaults to ``"reward_f"``.
            action: the action whose ``log π`` is computed. Defaults to ``"action"``.
            mask: optional validity mask inside each group. Defaults to ``("collector", "mask")``.
        """

        expert: NestedKey = "expert"
        agent: NestedKey = "agent"
        reward: NestedKey = "reward_f"
        action: NestedKey = "action"
        mask: NestedKey = ("collector", "mask")

    default_keys = _AcceptedKeys
    tensor_keys: _AcceptedKeys
    _network_name = "reward_network"
    reward_network: TensorDictModule
    reward_network_params: TensorDictParams
    target_reward_network_params: TensorDictParams

    def __init__(
        self,
        reward_network: TensorDictModuleBase,
        actor_network: TensorDictModuleBase,
        *,
        action_bound_eps: float = 1e-6,
        no_policy_key: NestedKey | None = None,
        expert_batch_size: int | None = None,
        agent_batch_size: int | None = None,
        sample_with_replacement: bool = False,
        gradient_penalty_coeff: float = 0.0,
        entropy_coeff: float = 0.0,
        generator: torch.Generator | None = None,
        reduction: Literal["none", "mean", "sum"] = "mean",
        penalty_skip_key: NestedKey | None = None,
        penalty_indicator_key: NestedKey | None = None,
    ) -> None:
        check_stochastic_actor(actor_network, who="AIRLDiscriminatorLoss")
        if not 0 <= action_bound_eps < 0.5:
            raise ValueError(f"action_bound_eps: expected 0 <= eps < 0.5, got {action_bound_eps}.")
        super().__init__(
            reward_network,
            network_fix="Use torchrl_irl.rewards.networks.AIRLRewardNet (writes 'reward_f').",
            expert_batch_size=expert_batch_size,
            agent_batch_size=agent_batch_size,
            sample_with_replacement=sample_with_replacement,
            gradient_penalty_coeff=gradient_penalty_coeff,
            entropy_coeff=entropy_coeff,
            generator=generator,
            reduction=reduction,
            penalty_skip_key=penalty_skip_key,
            penalty_indicator_key=penalty_indicator_key,
        )
        self.action_bound_eps = float(action_bound_eps)
        self.no_policy_key = no_policy_key
        # Kept out of the module tree: the policy's weights are neither trained nor checkpointed by this loss.
        self.__dict__["actor_network"] = actor_network
        self._warned_clamp = False

    @property
    def actor_network(self) -> TensorDictModuleBase:
        return self.__dict__["actor_network"]

    @property
    def out_keys(self) -> list[str]:
        return [
            *super().out_keys,
            "expert_log_prob",
            "agent_log_prob",
            "expert_clamped_fraction",
            "agent_clamped_fraction",
            "expert_reward_f_mean",
            "agent_reward_f_mean",
        ]

    def _input_keys(self) -> list[NestedKey]:
        keys = [*self.reward_network.in_keys, *self.actor_network.in_keys, self.tensor_keys.action]
        if self.no_policy_key is not None:
            keys.append(self.no_policy_key)
        return list(dict.fromkeys(k if isinstance(k, str) else tuple(k) for k in keys))

    def _logits(self, inputs: TensorDictBase, n_expert: int) -> tuple[torch.Tensor, dict[str, torch.Tensor]]:
        n = inputs.batch_size[0]
        f = self._read(self._run(inputs), self.tensor_keys.reward, "reward").reshape(n, -1).squeeze(-1)
        with torch.no_grad():
            log_pi, clamped = policy_log_prob(
                self.actor_network, inputs, action_key=self.tensor_keys.action, action_bound_eps=self.action_bound_eps
            )
        if clamped[:n_expert].any() and not self._warned_clamp:
            logger.warning(
                "AIRL: %d of %d expert actions lie within action_bound_eps=%g of the tanh bounds; they are clamped "
                "for log π (reported as expert_clamped_fraction; warned once).",
                int(clamped[:n_expert].sum()),
                n_expert,
                self.action_bound_eps,
            )
            self._warned_clamp = True
        log_pi = log_pi.to(f.dtype)
        if self.no_policy_key is not None:  # absorbing rows: no decision of the policy, log π = log 1 = 0
            log_pi = log_pi.masked_fill(inputs.get(self.no_policy_key).reshape(n).bool(), 0.0)
        f_det = f.detach()
        extra = {
            "expert_log_prob": log_pi[:n_expert].mean(),
            "agent_log_prob": log_pi[n_expert:].mean(),
            "expert_clamped_fraction": clamped[:n_expert].float().mean(),
            "agent_clamped_fraction": clamped[n_expert:].float().mean(),
            "expert_reward_f_mean": f_det[:n_expert].mean(),
            "agent_reward_f_mean": f_det[n_expert:].mean(),
        }
        return f - log_pi, extra

    def _penalised_output(self, inputs: TensorDictBase) -> torch.Tensor:
        return self._read(self._run(inputs), self.tensor_keys.reward, "reward")
