r"""Whole trajectories for Guided Cost Learning: padding to a horizon, assembly from batches, and ``D_samp``.

Finn, Levine & Abbeel (2016), "Guided Cost Learning", arXiv:1603.00448. GCL's cost loss
(:class:`~torchrl_irl.objectives.gcl.GCLCostLoss`) works on whole trajectories ``τ``, each with its cost
``c_θ(τ) = Σ_t c_θ(x_t, u_t)`` and its log-density ``log q(τ) = Σ_t log π(u_t|x_t)`` under the policy that
sampled it. This module holds

* :func:`episodes_to_trajectories` -- a flat TED set with ``episode`` ids (the demos) → ``[N, H]``;
* :class:`TrajectoryAssembler` -- collector batches ``[num_envs, T]`` → completed episodes ``[n, H]`` with the
  ``log q`` the collecting policy recorded (episodes spanning batches are carried over, never cut);

GCL's ``D_samp`` (:class:`~torchrl_irl.trainers.gcl_samples.SampleBank`: all past samples and their
log-densities under every past policy) lives with GCL, in :mod:`torchrl_irl.trainers.gcl_samples`.

Horizon convention (the same for demos and samples). A trajectory is the first ``H`` steps of an episode,
``H`` = the env's time limit unless set lower:

* an episode cut by the time limit at ``H`` is used as is: truncation is the horizon, not an event;
* an episode longer than ``H`` is cut to its first ``H`` steps (the MaxEnt model is over ``H``-step
  trajectories);
* an episode that *terminates* after ``L < H`` steps is completed with ``H − L`` absorbing steps
  (``absorbing = True``; ``mask`` stays true there, so they count in ``c_θ(τ)`` with the learned
  ``CostNetwork.absorbing_cost``; they contribute 0 to ``log q`` under every policy: the absorbing state has
  one action-free continuation);
* an episode *truncated* before ``H`` (a time limit shorter than ``H``) cannot be completed: it is an error.

Layout of a trajectory TensorDict ``[n, H]``: the kept per-step keys (observation(s), action), ``mask`` (bool,
the steps of ``τ``: real or absorbing) and ``absorbing`` (bool). Per-trajectory values travel beside it in a
:class:`TrajectoryInfo`.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import torch
from tensordict import TensorDict, TensorDictBase
from tensordict.utils import NestedKey

from torchrl_irl.data.demos import EPISODE_KEY, STEP_KEY

logger = logging.getLogger(__name__)

__all__ = [
    "ABSORBING_KEY",
    "MASK_KEY",
    "TrajectoryAssembler",
    "TrajectoryInfo",
    "episodes_to_trajectories",
]

MASK_KEY = "mask"
ABSORBING_KEY = "absorbing"


def _k(key: NestedKey) -> NestedKey:
    return key if isinstance(key, str) else tuple(key)


@dataclass
class TrajectoryInfo:
    """Per-trajectory values beside a ``[n, H]`` trajectory TensorDict.

    Attributes:
        length: real steps ``L`` (before absorbing padding), int64 ``[n]``.
        terminated: whether the episode terminated within the horizon (if ``L < H``, padded with ``H − L``
            absorbing steps), bool ``[n]``.
        log_q: ``Σ_t log π(u_t|x_t)`` recorded at collection time (``NaN`` for demos), float64 ``[n]``.
        spanning: the episode began in an earlier batch (possibly under an earlier policy), bool ``[n]``.
    """

    length: torch.Tensor
    terminated: torch.Tensor
    log_q: torch.Tensor
    spanning: torch.Tensor

    @classmethod
    def cat(cls, infos: Sequence[TrajectoryInfo]) -> TrajectoryInfo:
        return cls(*(torch.cat([getattr(i, f) for i in infos]) for f in ("length", "terminated", "log_q", "spanning")))

    def __getitem__(self, idx: Any) -> TrajectoryInfo:
        return TrajectoryInfo(self.length[idx], self.terminated[idx], self.log_q[idx], self.spanning[idx])


def _pad(steps: TensorDictBase, horizon: int, terminated: bool) -> TensorDict:
    """One episode ``[L]`` → ``[H]`` with ``mask`` / ``absorbing``; ``L ≤ H`` (terminated if ``L < H``)."""
    length = steps.shape[0]
    out = TensorDict({}, batch_size=[horizon])
    device = None
    for key in steps.keys(True, True):
        value = steps.get(key)
        pad = value.new_zeros((horizon - length, *value.shape[1:]))
        out.set(key, torch.cat([value, pad]) if length < horizon else value)
        device = value.device
    real = torch.arange(horizon, device=device) < length  # beside the steps (a GPU learner's batches)
    out.set(MASK_KEY, real | bool(terminated))
    out.set(ABSORBING_KEY, ~real & bool(terminated))
    return out


def _episode_to_trajectory(
    steps: TensorDictBase, horizon: int, terminated: bool, truncated: bool, *, where: str
) -> tuple[TensorDict, int, bool]:
    length = steps.shape[0]
    if length >= horizon:
        # a termination exactly at H needs no absorbing step; one after H is outside the trajectory
        return _pad(steps[:horizon], horizon, False), horizon, terminated and length == horizon
    if terminated:
        return _pad(steps, horizon, True), length, True
    why = "truncated by a time limit" if truncated else "not finished"
    raise ValueError(
        f"{where}: an episode of {length} steps was {why} before the horizon H={horizon}; GCL compares trajectories "
        f"over H steps and cannot complete it. Set horizon <= {length} (all trajectories are then cut to their first "
        "horizon steps) or give episodes that reach the horizon or terminate."
    )


def episodes_to_trajectories(
    transitions: TensorDictBase,
    horizon: int,
    keys: Sequence[NestedKey],
    *,
    episode_key: NestedKey = EPISODE_KEY,
    step_key: NestedKey = STEP_KEY,
    where: str = "demos",
) -> tuple[TensorDict, TrajectoryInfo]:
    """A flat TED set (demos: ``episode`` / ``step`` keys) → trajectories ``[num_episodes, H]`` (module convention).

    Args:
        transitions: flat ``[N]`` transitions, episodes contiguous or not (grouped by ``episode_key``, ordered by
            ``step_key``); ``("next", "terminated")`` / ``("next", "truncated")`` mark how each episode ended.
        horizon: ``H``.
        keys: the per-step keys kept (e.g. ``["observation_norm", "action"]``).

    Keyword Args:
        episode_key, step_key: where the episode id and the in-episode step are.
        where: what the data is, for error messages.

    Raises:
        KeyError: a kept key is missing.
        ValueError: an episode truncated before ``H`` (see the module docstring).

    Examples:
        >>> td = TensorDict({"observation": torch.randn(7, 3), "episode": torch.tensor([0, 0, 0, 1, 1, 1, 1]),
        ...                  "step": torch.tensor([0, 1, 2, 0, 1, 2, 3]),
        ...                  "next": {"terminated": torch.tensor([0, 0, 1, 0, 0, 0, 0]).bool().unsqueeze(-1),
        ...                           "truncated": torch.tensor([0, 0, 0, 0, 0, 0, 1]).bool().unsqueeze(-1)}}, [7])
        >>> traj, info = episodes_to_trajectories(td, 4, ["observation"])
        >>> traj.shape, info.length.tolist(), traj["absorbing"][0].tolist()
        (torch.Size([2, 4]), [3, 4], [False, False, False, True])
    """
    if horizon < 1:
        raise ValueError(f"horizon: expected a positive number of steps, got {horizon}.")
    keys = [_k(k) for k in keys]
    missing = [k for k in keys if k not in transitions.keys(True)]
    if missing:
        raise KeyError(f"{where}: {missing} missing (keys: {sorted(map(str, transitions.keys(True, True)))}).")
    episodes = transitions.get(episode_key)
    steps_idx = transitions.get(step_key)
    terminated = transitions.get(("next", "terminated")).reshape(-1).bool()
    truncated = transitions.get(("next", "truncated")).reshape(-1).bool()
    trajs, lengths, terms = [], [], []
    for ep in torch.unique(episodes):
        idx = (episodes == ep).nonzero().squeeze(-1)
        idx = idx[torch.argsort(steps_idx[idx])]
        last = idx[-1]
        traj, length, term = _episode_to_trajectory(
            transitions[idx].select(*keys),
            horizon,
            bool(terminated[last]),
            bool(truncated[last]),
            where=f"{where} episode {int(ep)}",
        )
        trajs.append(traj)
        lengths.append(length)
        terms.append(term)
    n = len(trajs)
    info = TrajectoryInfo(
        length=torch.tensor(lengths, dtype=torch.int64),
        terminated=torch.tensor(terms, dtype=torch.bool),
        log_q=torch.full((n,), math.nan, dtype=torch.float64),
        spanning=torch.zeros(n, dtype=torch.bool),
    )
    return torch.stack(trajs), info


class TrajectoryAssembler:
    """Turns collector batches ``[num_envs, T]`` into completed trajectories ``[n, H]`` (module convention).

    A collector cuts episodes at batch boundaries; an unfinished episode is carried over to the next batch and
    emitted once it ends, so ``D_samp`` only ever holds whole episodes -- no bias toward short episodes. Each
    emitted trajectory carries ``log q(τ) = Σ_t log π(u_t|x_t)`` summed from the log-probabilities the collecting
    policy recorded (``log_prob_key``) over its real steps; for an episode spanning a batch boundary this is the
    density of the process that actually sampled it (the policy changed in between), and it is flagged
    ``spanning``. With ``frames_per_batch = num_envs·H`` and no terminations no episode spans batches.

    The carried-over steps are in :meth:`state_dict`, so a resumed run emits exactly the same trajectories.

    Args:
        horizon: ``H``.
        keys: per-step keys kept (the cost network's and the actor's inputs, the action).

    Keyword Args:
        log_prob_key: the recorded ``log π(u|x)``. Default ``"action_log_prob"``.
    """

    def __init__(self, horizon: int, keys: Sequence[NestedKey], *, log_prob_key: NestedKey = "action_log_prob") -> None:
        if horizon < 1:
            raise ValueError(f"horizon: expected a positive number of steps, got {horizon}.")
        self.horizon = int(horizon)
        self.keys = list(dict.fromkeys(_k(k) for k in keys))
        self.log_prob_key = _k(log_prob_key)
        self._partial: dict[int, TensorDict] = {}
        self._partial_log_q: dict[int, float] = {}

    def add(self, batch: TensorDictBase) -> tuple[TensorDict, TrajectoryInfo] | None:
        """Add a batch ``[num_envs, T]`` (or ``[T]``); return the episodes it completed, or ``None``."""
        if batch.batch_dims == 1:
            batch = batch.unsqueeze(0)
        if batch.batch_dims != 2:
            raise ValueError(f"TrajectoryAssembler: expected a batch [num_envs, T], got {tuple(batch.batch_size)}.")
        needed = [*self.keys, self.log_prob_key, ("next", "done"), ("next", "terminated"), ("next", "truncated")]
        missing = [k for k in needed if k not in batch.keys(True)]
        if missing:
            raise KeyError(
                f"TrajectoryAssembler: {missing} missing from the batch (keys: "
                f"{sorted(map(str, batch.keys(True, True)))}); collect with a probabilistic actor that records "
                f"{self.log_prob_key!r} and an env with terminated/truncated flags (torchrl_irl.envs.make_env)."
            )
        trajs, infos = [], []
        done = batch.get(("next", "done")).reshape(batch.shape).bool()
        terminated = batch.get(("next", "terminated")).reshape(batch.shape).bool()
        truncated = batch.get(("next", "truncated")).reshape(batch.shape).bool()
        log_prob = batch.get(self.log_prob_key).reshape(batch.shape).to(torch.float64)
        kept = batch.select(*self.keys)
        for env in range(batch.shape[0]):
            start = 0
            ends = done[env].nonzero().squeeze(-1).tolist()
            for end in [*ends, None]:
                stop = batch.shape[1] if end is None else end + 1
                if stop <= start:
                    continue
                piece = kept[env, start:stop]
                piece_log_q = float(log_prob[env, start:stop][: max(self.horizon - self._len(env), 0)].sum())
                if env in self._partial:
                    spanning = True
                    if self._partial[env].shape[0] < self.horizon:  # beyond H nothing more is needed
                        self._partial[env] = torch.cat(
                            [self._partial[env], piece[: self.horizon - self._partial[env].shape[0]]]
                        )
                    self._partial_log_q[env] += piece_log_q
                else:
                    spanning = False
                    self._partial[env] = piece[: self.horizon].clone()
                    self._partial_log_q[env] = piece_log_q
                if end is not None:
                    steps = self._partial.pop(env)
                    log_q = self._partial_log_q.pop(env)
                    traj, length, term = _episode_to_trajectory(
                        steps,
                        self.horizon,
                        bool(terminated[env, end]),
                        bool(truncated[env, end]),
                        where=f"sampled episode (env {env})",
                    )
                    trajs.append(traj)
                    infos.append(
                        TrajectoryInfo(
                            torch.tensor([length]),
                            torch.tensor([term]),
                            torch.tensor([log_q], dtype=torch.float64),
                            torch.tensor([spanning]),
                        )
                    )
                start = stop
        if not trajs:
            return None
        return torch.stack(trajs), TrajectoryInfo.cat(infos)

    def _len(self, env: int) -> int:
        part = self._partial.get(env)
        return 0 if part is None else part.shape[0]

    def reset(self) -> None:
        """Drop the episodes in progress (when the collector restarts its episodes, e.g. a TorchRL Collector on
        resume: their carried-over steps would otherwise be joined to a new episode)."""
        self._partial.clear()
        self._partial_log_q.clear()

    @property
    def num_partial(self) -> int:
        """Episodes in progress (carried over to the next batch)."""
        return len(self._partial)

    def state_dict(self) -> dict[str, Any]:
        return {
            "envs": sorted(self._partial),
            "steps": [self._partial[e].to_dict() for e in sorted(self._partial)],
            "lengths": [self._partial[e].shape[0] for e in sorted(self._partial)],
            "log_q": [self._partial_log_q[e] for e in sorted(self._partial)],
        }

    def load_state_dict(self, state: dict[str, Any]) -> None:
        self._partial = {
            int(e): TensorDict(s, batch_size=[int(n)])
            for e, s, n in zip(state["envs"], state["steps"], state["lengths"], strict=True)
        }
        self._partial_log_q = {int(e): float(q) for e, q in zip(state["envs"], state["log_q"], strict=True)}
