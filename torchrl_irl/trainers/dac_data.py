r"""The data side of off-policy adversarial imitation (DAC): absorbing transitions, the agent replay, its networks.

Kostrikov et al. (2019, "Discriminator-Actor-Critic", arXiv:1809.02925) run GAIL's discriminator and an
off-policy actor-critic on one replay of agent transitions, and cure the survival / early-termination bias of
a learned reward with an explicit **absorbing state** ``s_a``: every terminated episode continues
``s_T → s_a → s_a → ...``, the discriminator prices ``s_a`` like any other state, and the critic bootstraps
through it (the paper's §4.2). This module turns collected TED batches (and the demos) into those transitions:

* each observation gets an indicator feature, ``observation_dac = [observation_norm, 0]`` on real states and
  ``[0, ..., 0, 1]`` on the absorbing state (:data:`DAC_OBS_KEY`);
* a *terminated* transition ``(s, a, s')`` is stored with ``s_a`` as its next state and ``terminated`` cleared
  (its target bootstraps into ``Q(s_a)``), and one extra entry ``(s_a, 0, s_a)`` -- its own replay row, flagged
  ``absorbing`` -- is added after it; its target bootstraps too, so ``Q(s_a) = r(s_a)/(1 − γ)`` is learned by
  TD, never written in by hand;
* a *truncated* transition (time limit) keeps its real next state and bootstraps from it; it gets no absorbing
  entry. Without the absorbing state (``absorbing=False``) a terminated transition keeps ``terminated`` set and
  does not bootstrap.

The expert side gets the same treatment (:func:`dac_transitions` on the demos), so both sides of the
discriminator hold one absorbing entry per termination: ``D(s_a)`` learns whether the agent ends episodes more
often per step than the expert.

The actor reads ``observation_norm`` only (the lean collector feeds it exactly that); absorbing rows carry zeros
there and are left out of the actor and temperature losses
(:class:`~torchrl_irl.trainers.updates_sac.SACUpdate`), so the policy is never fitted to a state it cannot
be in. The critic (:func:`make_dac_qvalue`) reads the indicator and ignores the action in ``s_a``: the
absorbing state's value has no action to depend on.
"""

from __future__ import annotations

from collections.abc import Sequence

import torch
from tensordict import TensorDict, TensorDictBase
from tensordict.nn import TensorDictModule
from torch import nn
from torchrl.data import LazyTensorStorage, TensorDictReplayBuffer, TensorSpec
from torchrl.modules import MLP, ProbabilisticActor, ValueOperator

from torchrl_irl.envs import NORM_KEY
from torchrl_irl.rewards.artefact import absorbing_features
from torchrl_irl.rewards.transform import LearnedReward

__all__ = [
    "ABSORBING_KEY",
    "DAC_OBS_KEY",
    "AbsorbingQNet",
    "BoxUniform",
    "dac_transitions",
    "make_agent_replay",
    "make_dac_qvalue",
    "uniform_random_actor",
]

#: bool ``[*, 1]``: the state is the absorbing state (root: this row's state; under ``next``: its next state).
ABSORBING_KEY = "absorbing"
#: float ``[*, obs_dim + 1]``: ``observation_norm`` with the absorbing indicator as its last feature.
DAC_OBS_KEY = "observation_dac"

_FLAGS = ("terminated", "truncated", "done")


def _with_indicator(obs: torch.Tensor, absorbing: torch.Tensor) -> torch.Tensor:
    """``[obs, 0]`` on real rows, ``[0, ..., 0, 1]`` on absorbing ones (the exported DAC reward's arithmetic too)."""
    return absorbing_features(obs, absorbing)


@torch.no_grad()
def dac_transitions(
    tensordict: TensorDictBase, *, absorbing: bool, obs_key: str = NORM_KEY, action_key: str = "action"
) -> TensorDict:
    """The replay rows of a TED batch (or of the demos): flat, with the indicator feature and absorbing entries.

    Args:
        tensordict: TED transitions of any batch shape, with ``obs_key`` at the root and under ``next``,
            ``action_key`` and ``("next", "terminated" | "truncated")`` (``done`` is recomputed).

    Keyword Args:
        absorbing: complete each terminated transition with the absorbing state (module docstring); ``False``
            keeps terminations as they are (no bootstrap).
        obs_key: the (normalised) observation the networks read.
        action_key: the action.

    Returns:
        A flat TensorDict, the batch's rows in order and then one ``(s_a, 0, s_a)`` row per termination, with
        ``obs_key``, :data:`DAC_OBS_KEY`, :data:`ABSORBING_KEY` and ``action_key`` at the root and
        ``obs_key``, :data:`DAC_OBS_KEY`, :data:`ABSORBING_KEY`, ``terminated``, ``truncated`` and ``done`` under
        ``next``; no reward (the learned reward is written when a batch is sampled, never stored).

    Raises:
        KeyError: a key above is missing (the message lists the keys the batch has).

    Examples:
        >>> td = TensorDict({"observation_norm": torch.ones(3, 2), "action": torch.ones(3, 1), "next": {
        ...     "observation_norm": torch.ones(3, 2),
        ...     "terminated": torch.tensor([[False], [False], [True]]),
        ...     "truncated": torch.zeros(3, 1, dtype=torch.bool)}}, [3])
        >>> rows = dac_transitions(td, absorbing=True)
        >>> rows["absorbing"].squeeze(-1).tolist(), rows["next", "absorbing"].squeeze(-1).tolist()
        ([False, False, False, True], [False, False, True, True])
        >>> rows["next", "terminated"].any().item(), rows["observation_dac"][-1].tolist()
        (False, [0.0, 0.0, 1.0])
    """
    needed = [obs_key, action_key, ("next", obs_key), ("next", "terminated"), ("next", "truncated")]
    missing = [k for k in needed if k not in tensordict.keys(True)]
    if missing:
        raise KeyError(
            f"dac_transitions: {missing} missing (keys: {sorted(map(str, tensordict.keys(True, True)))}); the replay "
            "needs TED transitions with the normalised observation (make_env / GymVectorCollector with obs_norm)."
        )
    flat = tensordict.reshape(-1)
    n = flat.batch_size[0]
    obs = flat.get(obs_key).float()
    next_obs = flat.get(("next", obs_key)).float()
    action = flat.get(action_key)
    terminated = flat.get(("next", "terminated")).reshape(n, 1).bool()
    truncated = flat.get(("next", "truncated")).reshape(n, 1).bool() & ~terminated
    real = torch.zeros(n, 1, dtype=torch.bool)
    if absorbing:
        next_absorbing = terminated
        terminated = torch.zeros_like(terminated)  # bootstraps into Q(s_a) instead
    else:
        next_absorbing = real
    rows = TensorDict(
        {
            obs_key: obs,
            DAC_OBS_KEY: _with_indicator(obs, real),
            ABSORBING_KEY: real,
            action_key: action,
            "next": {
                obs_key: next_obs * (~next_absorbing).to(next_obs.dtype),
                DAC_OBS_KEY: _with_indicator(next_obs, next_absorbing),
                ABSORBING_KEY: next_absorbing,
                "terminated": terminated,
                "truncated": truncated,
                "done": terminated | truncated,
            },
        },
        batch_size=[n],
    )
    k = int(next_absorbing.sum())
    if k == 0:
        return rows
    # One (s_a, 0, s_a) self-loop per termination, its own row; it bootstraps (Q(s_a) = r(s_a) + γ Q(s_a)).
    template = rows[:1].expand(k).clone()
    yes = torch.ones(k, 1, dtype=torch.bool)
    no = torch.zeros(k, 1, dtype=torch.bool)
    zeros = torch.zeros(k, obs.shape[-1])
    loop = {obs_key: zeros, DAC_OBS_KEY: _with_indicator(zeros, yes), ABSORBING_KEY: yes}
    for key, value in loop.items():
        template.set(key, value)
        template.set(("next", key), value)
    template.set(action_key, torch.zeros_like(template.get(action_key)))
    for flag in _FLAGS:
        template.set(("next", flag), no)
    return torch.cat([rows, template], 0)


class AbsorbingQNet(nn.Module):
    """``Q(s, a)`` over ``[observation_dac, action]`` that ignores the action in the absorbing state.

    The last observation feature is the absorbing indicator (:func:`dac_transitions`); the action is multiplied by
    ``1 − indicator`` before the MLP, so ``Q(s_a, ·)`` is one learned value (the paper's ``Q(s_a, ·)``), whatever
    action the target policy samples there.
    """

    def __init__(self, obs_dim: int, action_dim: int, *, hidden_sizes: Sequence[int] = (256, 256)) -> None:
        super().__init__()
        self.mlp = MLP(in_features=obs_dim + 1 + action_dim, out_features=1, num_cells=list(hidden_sizes))

    def forward(self, observation: torch.Tensor, action: torch.Tensor) -> torch.Tensor:
        real = 1 - observation[..., -1:]
        return self.mlp(torch.cat([observation, action * real], -1))


def make_dac_qvalue(obs_dim: int, action_dim: int, *, hidden_sizes: Sequence[int] = (256, 256)) -> ValueOperator:
    """:class:`AbsorbingQNet` as TorchRL's ``ValueOperator`` (reads :data:`DAC_OBS_KEY` and ``action``, writes
    ``state_action_value``), the critic :class:`~torchrl.objectives.SACLoss` takes."""
    return ValueOperator(AbsorbingQNet(obs_dim, action_dim, hidden_sizes=hidden_sizes), in_keys=[DAC_OBS_KEY, "action"])


class BoxUniform(torch.distributions.Independent):
    """The uniform distribution on the box ``[low, high]`` (one event over the action dimensions)."""

    def __init__(self, low: torch.Tensor, high: torch.Tensor) -> None:
        super().__init__(torch.distributions.Uniform(low, high), 1)

    @property
    def deterministic_sample(self) -> torch.Tensor:
        return self.mean


class _Bounds(nn.Module):
    def __init__(self, low: torch.Tensor, high: torch.Tensor) -> None:
        super().__init__()
        self.register_buffer("low", low.clone().float())
        self.register_buffer("high", high.clone().float())

    def forward(self, observation: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        shape = (*observation.shape[:-1], *self.low.shape)
        return self.low.expand(shape), self.high.expand(shape)


def uniform_random_actor(action_spec: TensorSpec, *, in_key: str = NORM_KEY) -> ProbabilisticActor:
    """A policy drawing actions uniformly in the action spec's box: the random warm-up frames of an off-policy run.

    Built like :func:`~torchrl_irl.networks.make_actor`'s actors (one parameter module, one distribution), so the
    lean collector (:class:`~torchrl_irl.collectors.GymVectorCollector`) runs it as it runs the trained policy.
    """
    low, high = action_spec.space.low, action_spec.space.high
    module = TensorDictModule(_Bounds(low, high), in_keys=[in_key], out_keys=["low", "high"])
    return ProbabilisticActor(
        module, in_keys=["low", "high"], spec=action_spec, distribution_class=BoxUniform, return_log_prob=True
    )


def make_agent_replay(capacity: int, batch_size: int, reward: LearnedReward) -> TensorDictReplayBuffer:
    """TorchRL's replay of agent transitions (``LazyTensorStorage``, uniform sampling) whose samples are priced on the way out.

    ``reward`` (a :class:`~torchrl_irl.rewards.transform.LearnedReward` over the live discriminator) is the
    buffer's sample-time transform: every sampled batch gets ``("next", "reward")`` from the discriminator as it is
    at that moment; the stored rows hold no reward at all.
    """
    if capacity < 1 or batch_size < 1:
        raise ValueError(f"buffer_size and batch_size: expected >= 1, got {capacity} and {batch_size}.")
    return TensorDictReplayBuffer(storage=LazyTensorStorage(capacity), batch_size=batch_size, transform=reward)
