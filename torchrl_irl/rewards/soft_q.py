"""The reward a discrete soft-Q function implies (IQ-Learn's inverse soft Bellman operator), as a reward network."""

from __future__ import annotations

from collections.abc import Sequence

import torch
from tensordict import TensorDictBase
from tensordict.nn import TensorDictModuleBase
from tensordict.utils import NestedKey

from torchrl_irl.networks import make_discrete_qvalue

__all__ = ["IQ_REWARD_KEY", "SoftQReward"]

IQ_REWARD_KEY = "reward_iq"


def _nested(key: NestedKey) -> tuple[str, ...]:
    return (key,) if isinstance(key, str) else tuple(key)


class SoftQReward(TensorDictModuleBase):
    r"""``r_Q(s, a, s') = Q(s, a) − γ (1 − terminated) · α logsumexp_{a'} Q(s', a') / α`` from a discrete Q-network.

    IQ-Learn (Garg et al. 2021, arXiv:2106.12142) learns a soft-Q function; the reward it implies is the inverse
    soft Bellman operator applied to it (:meth:`torchrl_irl.objectives.IQLearnLoss.recovered_reward`, the same
    arithmetic). Its expectation over ``s' ~ p(·|s, a)`` is the reward under which ``Q`` is soft-optimal; one
    sample ``s'`` is a single-sample estimate of it. Bootstrapping stops on ``("next", "terminated")`` only.

    Holds the Q-network (``qvalue``, :func:`~torchrl_irl.networks.make_discrete_qvalue`): build the IQ-Learn loss
    on ``SoftQReward(...).qvalue`` and the exported reward is the trained Q-function, nothing copied. Listed in
    :data:`torchrl_irl.rewards.artefact.BUILDERS`, so a run's ``reward/`` artefact loads with
    :meth:`~torchrl_irl.rewards.transform.LearnedReward.from_run` (form ``"f"``, ``in_key="reward_iq"``).

    Args:
        num_actions, obs_dim: the action count and the observation width.

    Keyword Args:
        gamma: discount ``γ`` (the one the Q-function was trained with).
        alpha: soft-Q temperature ``α``.
        hidden_sizes: MLP widths of the Q-network.
        observation_key: the observation read at the root and under ``next``.
        action_key: the action (one-hot or index).
        terminated_key: the termination flag.
        out_key: where ``r_Q`` is written (``[*, 1]``).
    """

    def __init__(
        self,
        num_actions: int,
        obs_dim: int,
        *,
        gamma: float,
        alpha: float,
        hidden_sizes: Sequence[int] = (256, 256),
        observation_key: NestedKey = "observation",
        action_key: NestedKey = "action",
        terminated_key: NestedKey = ("next", "terminated"),
        out_key: NestedKey = IQ_REWARD_KEY,
    ) -> None:
        super().__init__()
        if not 0.0 <= gamma < 1.0 or not alpha > 0.0:
            raise ValueError(f"SoftQReward: expected 0 <= gamma < 1 and alpha > 0, got gamma={gamma}, alpha={alpha}.")
        self.gamma, self.alpha, self.num_actions = float(gamma), float(alpha), int(num_actions)
        self.qvalue = make_discrete_qvalue(num_actions, obs_dim, hidden_sizes=hidden_sizes, in_key=observation_key)
        self.observation_key, self.action_key, self.terminated_key = observation_key, action_key, terminated_key
        self.in_keys = [observation_key, action_key, ("next", *_nested(observation_key)), terminated_key]
        self.out_keys = [out_key]

    def _q(self, obs: torch.Tensor) -> torch.Tensor:
        return self.qvalue.module(obs)

    def forward(self, tensordict: TensorDictBase) -> TensorDictBase:
        q_all = self._q(tensordict.get(self.observation_key))
        action = tensordict.get(self.action_key)
        index = (
            action.argmax(-1) if action.shape[-1:] == (self.num_actions,) and action.dim() == q_all.dim() else action
        )
        q = q_all.gather(-1, index.reshape(q_all.shape[:-1]).long().unsqueeze(-1))
        v_next = self.alpha * torch.logsumexp(
            self._q(tensordict.get(("next", *_nested(self.observation_key)))) / self.alpha, -1, keepdim=True
        )
        not_terminated = (~tensordict.get(self.terminated_key).bool()).to(q.dtype).reshape(q.shape)
        tensordict.set(self.out_keys[0], q - self.gamma * not_terminated * v_next)
        return tensordict
