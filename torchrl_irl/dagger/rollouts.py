"""Whole-episode rollouts for batched and unbatched TorchRL envs (validation, evaluation, demo collection)."""

from __future__ import annotations

import logging
from collections.abc import Callable

import torch
from tensordict import TensorDictBase
from torchrl.envs import EnvBase, ExplorationType, set_exploration_type

from torchrl_irl.data.demos import EPISODE_KEY, STEP_KEY
from torchrl_irl.devices import module_device

logger = logging.getLogger(__name__)

__all__ = ["first_episode_mask", "rollout_episodes"]


def first_episode_mask(done: torch.Tensor) -> torch.Tensor:
    """``[*batch, T]`` mask of the steps up to and including each env's first ``done`` (``done``: ``[*batch, T(, 1)]``)."""
    if done.dim() >= 2 and done.shape[-1] == 1:
        done = done.squeeze(-1)
    d = done.to(torch.int64)
    return (d.cumsum(-1) - d) == 0


def _annotate(td: TensorDictBase, episode: int) -> TensorDictBase:
    n = td.shape[0]
    td = td.clone(False)
    td.set(EPISODE_KEY, torch.full((n,), episode, dtype=torch.int64))
    td.set(STEP_KEY, torch.arange(n, dtype=torch.int64))
    return td


@torch.no_grad()
def rollout_episodes(
    policy: Callable[[TensorDictBase], TensorDictBase] | None,
    env: EnvBase,
    num_episodes: int,
    *,
    max_steps: int,
    seed: int | None = None,
    exploration: ExplorationType = ExplorationType.DETERMINISTIC,
) -> TensorDictBase:
    """Run ``num_episodes`` complete episodes and return them as one flat ``[N]`` TED TensorDict.

    Each transition gets ``"episode"`` (0, 1, ...) and ``"step"`` (index inside its episode), as the demo format
    (:mod:`torchrl_irl.data.demos`), so :func:`~torchrl_irl.data.episode_returns` applies.

    An unbatched env runs episode after episode (``break_when_any_done``). A batched env with batch size
    ``[B]`` runs ``ceil(num_episodes / B)`` rollouts of ``max_steps`` steps and keeps each env's *first*
    episode (TorchRL resets finished envs and carries on; what follows is dropped).

    Raises:
        ValueError: ``num_episodes < 1`` or an env with more than one batch dimension.
        RuntimeError: an episode did not end within ``max_steps`` (raise ``max_steps`` or add a time limit).
    """
    if num_episodes < 1:
        raise ValueError(f"num_episodes: expected >= 1, got {num_episodes}.")
    if seed is not None:
        env.set_seed(seed)
    batch = env.batch_size
    episodes = []
    cast = module_device(policy).type != "cpu"  # a GPU policy on CPU envs: TorchRL moves each step across
    with set_exploration_type(exploration):
        if len(batch) == 0:
            for ep in range(num_episodes):
                td = env.rollout(max_steps, policy, break_when_any_done=True, auto_cast_to_device=cast)
                if not bool(td[-1]["next", "done"].all()):
                    raise RuntimeError(
                        f"rollout_episodes: episode {ep} did not end within max_steps={max_steps}; raise "
                        "max_steps or give the env a time limit."
                    )
                episodes.append(_annotate(td, ep))
        elif len(batch) == 1:
            ep = 0
            while ep < num_episodes:
                td = env.rollout(max_steps, policy, break_when_any_done=False, auto_cast_to_device=cast)
                done = td["next", "done"]
                finished = done.reshape(*td.shape, -1).any(-1).any(-1)
                if not bool(finished.all()):
                    raise RuntimeError(
                        f"rollout_episodes: {int((~finished).sum())} of {batch[0]} envs did not finish an episode "
                        f"within max_steps={max_steps}; raise max_steps to the env's horizon."
                    )
                mask = first_episode_mask(done)
                for b in range(min(batch[0], num_episodes - ep)):
                    episodes.append(_annotate(td[b][mask[b]], ep))
                    ep += 1
        else:
            raise ValueError(f"env: expected an unbatched env or batch size [B], got batch size {list(batch)}.")
    return torch.cat(episodes, 0)
