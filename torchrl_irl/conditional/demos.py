"""Command-labelled demonstrations and per-command success rates on :class:`PointMassNavEnv`."""

from __future__ import annotations

import logging
from collections.abc import Callable
from typing import Any

import torch
from tensordict import TensorDict, TensorDictBase
from torchrl.envs import ExplorationType

from torchrl_irl.conditional.env import COMMAND_KEY, COMMAND_NAMES, PointMassNavEnv
from torchrl_irl.dagger.rollouts import rollout_episodes
from torchrl_irl.data.demos import EPISODE_KEY, STEP_KEY, to_demo_format

logger = logging.getLogger(__name__)

__all__ = ["collect_command_demos", "success_rate_per_command"]


def _demo_format(td: TensorDictBase) -> TensorDict:
    """The flat demo format of :mod:`torchrl_irl.data.demos` (its episode/step ids kept) plus ``command``."""
    n = td.shape[0]
    out = to_demo_format(td, episode=td[EPISODE_KEY], step=td[STEP_KEY])
    out[COMMAND_KEY] = td[COMMAND_KEY].reshape(n).to(torch.int64)
    out["next", COMMAND_KEY] = td["next", COMMAND_KEY].reshape(n).to(torch.int64)
    return out


@torch.no_grad()
def collect_command_demos(
    expert: Callable[[TensorDictBase], TensorDictBase],
    num_episodes: int,
    *,
    seed: int,
    env_kwargs: dict[str, Any] | None = None,
) -> TensorDict:
    """``num_episodes`` expert episodes with balanced commands (episode ``k`` gets command ``k mod K``).

    Returns the flat TED demo format of :mod:`torchrl_irl.data.demos` plus ``command`` (int64 ``[N]``, root
    and ``next``), the label that conditional imitation learns from (Codevilla et al. 2018, arXiv:1710.02410).
    """
    if num_episodes < 1:
        raise ValueError(f"num_demos: expected >= 1 episodes, got {num_episodes}.")
    kwargs = dict(env_kwargs or {})
    kwargs.pop("command", None)
    env = PointMassNavEnv((num_episodes,), seed=seed, **kwargs)
    env.command = torch.arange(num_episodes) % env.num_commands
    eps = rollout_episodes(expert, env, num_episodes, max_steps=env.horizon, exploration=ExplorationType.DETERMINISTIC)
    return _demo_format(eps)


@torch.no_grad()
def success_rate_per_command(
    policy: Callable[[TensorDictBase], TensorDictBase],
    *,
    num_episodes_per_command: int,
    seed: int,
    env_kwargs: dict[str, Any] | None = None,
) -> dict[str, float]:
    """Fraction of episodes that reach the commanded goal, per command (``{"A": ..., "B": ..., "C": ...}``).

    Each command gets ``num_episodes_per_command`` episodes from the same start states (same ``seed``), so
    the rates differ only by where the command sends the point mass. The policy acts deterministically.
    """
    if num_episodes_per_command < 1:
        raise ValueError(f"num_episodes_per_command: expected >= 1, got {num_episodes_per_command}.")
    kwargs = dict(env_kwargs or {})
    kwargs.pop("command", None)
    out: dict[str, float] = {}
    env = PointMassNavEnv((num_episodes_per_command,), seed=seed, **kwargs)
    for c in range(env.num_commands):
        env.command = c
        eps = rollout_episodes(policy, env, num_episodes_per_command, max_steps=env.horizon, seed=seed)
        ids = eps[EPISODE_KEY]
        success = torch.zeros(num_episodes_per_command)
        success.index_add_(0, ids, eps["next", "terminated"].reshape(-1).float())
        out[COMMAND_NAMES[c] if c < len(COMMAND_NAMES) else str(c)] = float(success.clamp(max=1).mean())
    return out
