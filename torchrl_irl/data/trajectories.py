r"""Whole trajectories for Guided Cost Learning: padding to a horizon, assembly from batches, and ``D_samp``.

Finn, Levine & Abbeel (2016), "Guided Cost Learning", arXiv:1603.00448. GCL's cost loss
(:class:`~torchrl_irl.objectives.gcl.GCLCostLoss`) works on whole trajectories ``τ``, each with its cost
``c_θ(τ) = Σ_t c_θ(x_t, u_t)`` and its log-density ``log q(τ) = Σ_t log π(u_t|x_t)`` under the policy that
sampled it. This module holds

* :func:`episodes_to_trajectories` -- a flat TED set with ``episode`` ids (the demos) → ``[N, H]``;
* :class:`TrajectoryAssembler` -- collector batches ``[num_envs, T]`` → completed episodes ``[n, H]`` with the
  ``log q`` the collecting policy recorded (episodes spanning batches are carried over, never cut);
* :class:`PackedTrajectories` -- ``[n, H]`` trajectories stored by their real steps only (memory in proportion to
  the transitions, not to ``n·H``), given back in the padded layout on indexing;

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
from torchrl.data import LazyTensorStorage, TensorDictReplayBuffer
from torchrl.data.replay_buffers import RandomSampler

from torchrl_irl.data.demos import EPISODE_KEY, STEP_KEY

logger = logging.getLogger(__name__)

__all__ = [
    "ABSORBING_KEY",
    "MASK_KEY",
    "PackedTrajectories",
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


class PackedTrajectories:
    r"""Trajectories ``[n, H]`` stored by their real steps: memory in proportion to the transitions, not ``n·H``.

    A trajectory in the layout of this module is its ``L`` real steps followed by ``H − L`` steps that carry no
    data: absorbing steps (``mask`` and ``absorbing`` true, every other key zero) after a termination, or padding
    (``mask`` false, zeros). Only the real steps are kept -- in a TorchRL
    :class:`~torchrl.data.TensorDictReplayBuffer` over a flat :class:`~torchrl.data.LazyTensorStorage` of steps,
    doubled when full -- with each trajectory's first row, ``L`` and the kind of its tail; indexing gives back
    the padded ``[n, H]`` TensorDict exactly. On a task whose episodes end early (a hopper that falls in 20 steps
    of a 1000-step horizon) this is the difference between megabytes and gigabytes, in memory and checkpoints.

    :meth:`extend` refuses (one line naming the trajectory or key) a trajectory it could not give back exactly: a
    real step after a padding or absorbing one, a tail that mixes the two, or a non-zero value in the tail.

    Args:
        horizon: ``H``.

    Keyword Args:
        capacity: initial number of real steps the storage holds (doubled when full).

    Examples:
        >>> td = TensorDict({"observation": torch.arange(6.0).reshape(2, 3, 1),
        ...                  "mask": torch.tensor([[True, True, True], [True, False, False]]),
        ...                  "absorbing": torch.tensor([[False, True, True], [False, False, False]])}, [2, 3])
        >>> td["observation"][0, 1:] = 0.0  # absorbing steps carry no data
        >>> td["observation"][1, 1:] = 0.0  # nor does padding
        >>> packed = PackedTrajectories(3, capacity=1)
        >>> packed.extend(td)
        >>> len(packed), packed.num_steps, packed.length.tolist()
        (2, 2, [1, 1])
        >>> bool((packed[torch.tensor([1, 0])] == td[torch.tensor([1, 0])]).all())
        True
    """

    def __init__(self, horizon: int, *, capacity: int = 65_536) -> None:
        if horizon < 1:
            raise ValueError(f"horizon: expected a positive number of steps, got {horizon}.")
        if capacity < 1:
            raise ValueError(f"capacity: expected >= 1 steps, got {capacity}.")
        self.horizon = int(horizon)
        self._capacity = int(capacity)
        self._rb = self._make_buffer(self._capacity)
        self.start = torch.zeros(0, dtype=torch.int64)  # first storage row of each trajectory
        self.length = torch.zeros(0, dtype=torch.int64)  # its real steps L
        self.absorbing_tail = torch.zeros(0, dtype=torch.bool)  # H − L absorbing steps (else padding)
        self._keys: list[NestedKey] | None = None

    @staticmethod
    def _make_buffer(capacity: int) -> TensorDictReplayBuffer:
        return TensorDictReplayBuffer(storage=LazyTensorStorage(capacity), sampler=RandomSampler())

    def __len__(self) -> int:
        return int(self.length.numel())

    @property
    def num_steps(self) -> int:
        """Real steps stored (the rows of the storage in use)."""
        return len(self._rb)

    @property
    def capacity(self) -> int:
        """Real steps the storage holds before it next doubles."""
        return self._capacity

    @property
    def replay_buffer(self) -> TensorDictReplayBuffer:
        """The TorchRL replay buffer holding the real steps, ``[num_steps]`` in order of :meth:`extend`."""
        return self._rb

    def _grow(self, needed: int) -> None:
        if needed <= self._capacity:
            return
        capacity = self._capacity
        while capacity < needed:
            capacity *= 2
        old = self._rb.storage[slice(0, self.num_steps)] if self.num_steps else None
        self._rb = self._make_buffer(capacity)
        self._capacity = capacity
        if old is not None:
            self._rb.extend(old)
        logger.debug("PackedTrajectories: storage grown to %d steps.", capacity)

    @torch.no_grad()
    def extend(self, trajectories: TensorDictBase, *, where: str = "PackedTrajectories.extend") -> None:
        """Append trajectories ``[n, H]`` (this module's layout, ``mask`` required, ``absorbing`` optional)."""
        if trajectories.batch_dims != 2 or trajectories.shape[1] != self.horizon:
            raise ValueError(
                f"{where}: expected trajectories [n, {self.horizon}], got {tuple(trajectories.batch_size)}."
            )
        n = trajectories.shape[0]
        if n == 0:
            return
        if MASK_KEY not in trajectories.keys():
            raise KeyError(f"{where}: the trajectories lack {MASK_KEY!r} (episodes_to_trajectories writes it).")
        keys = [k for k in trajectories.keys(True, True) if k not in (MASK_KEY, ABSORBING_KEY)]
        if self._keys is not None and set(keys) != set(self._keys):
            raise KeyError(f"{where}: the trajectories hold {sorted(map(str, keys))}, the stored ones "
                           f"{sorted(map(str, self._keys))}.")  # fmt: skip
        mask = trajectories.get(MASK_KEY).reshape(n, self.horizon).bool().cpu()
        absorbing = trajectories.get(ABSORBING_KEY, None)
        absorbing = torch.zeros_like(mask) if absorbing is None else absorbing.reshape(n, self.horizon).bool().cpu()
        real = mask & ~absorbing
        length = real.sum(1)
        prefix = torch.arange(self.horizon) < length[:, None]
        tail = ~prefix
        bad = (real != prefix).any(1)
        if bad.any():
            i = int(bad.nonzero()[0])
            raise ValueError(
                f"{where}: trajectory {i} has a real step after a padding or absorbing one; real steps come first "
                "(episodes_to_trajectories, TrajectoryAssembler)."
            )
        tail_absorbing = (tail & absorbing).any(1)
        uniform = torch.where(
            tail_absorbing, ((tail & mask & absorbing) == tail).all(1), ((tail & ~mask) == tail).all(1)
        )
        if not uniform.all():
            i = int((~uniform).nonzero()[0])
            raise ValueError(
                f"{where}: trajectory {i} ends in a mix of absorbing and padding steps; its tail must be one or the "
                "other."
            )
        flat_tail = tail.reshape(-1)
        for key in keys:
            value = trajectories.get(key)
            value = value.reshape(n * self.horizon, *value.shape[2:])
            if flat_tail.any() and bool((value[flat_tail.to(value.device)] != 0).any()):
                raise ValueError(
                    f"{where}: {key!r} is not zero on padding or absorbing steps; they carry no data (the padded "
                    "layout of torchrl_irl.data.trajectories), so only real steps can be stored."
                )
        steps = trajectories.select(*keys)[prefix.to(trajectories.device)].cpu()
        self._grow(self.num_steps + steps.shape[0])
        start = self.num_steps + torch.cumsum(length, 0) - length
        if steps.shape[0]:
            self._rb.extend(steps)
        self.start = torch.cat([self.start, start])
        self.length = torch.cat([self.length, length])
        self.absorbing_tail = torch.cat([self.absorbing_tail, tail_absorbing])
        self._keys = keys if self._keys is None else self._keys

    def _index(self, index: torch.Tensor | slice | None) -> torch.Tensor:
        if index is None:
            return torch.arange(len(self))
        if isinstance(index, slice):
            return torch.arange(len(self))[index]
        return torch.as_tensor(index, dtype=torch.int64).reshape(-1).cpu()

    def steps(self, index: torch.Tensor | slice | None = None) -> tuple[TensorDict, torch.Tensor]:
        """The real steps of trajectories ``index`` (all by default), flat ``[ΣL]`` in order, and the position in
        ``index`` of the trajectory each belongs to (int64 ``[ΣL]``)."""
        idx = self._index(index)
        length = self.length[idx]
        owner = torch.repeat_interleave(torch.arange(idx.numel()), length)
        if owner.numel() == 0:
            none = torch.zeros(0, dtype=torch.int64)
            return (self._rb.storage[none].select(*self._keys) if self.num_steps else TensorDict({}, [0])), owner
        if index is None:  # every step, in storage order
            rows: torch.Tensor | slice = slice(0, self.num_steps)
        else:
            offset = torch.arange(owner.numel()) - (torch.cumsum(length, 0) - length)[owner]  # step t of its own
            rows = self.start[idx][owner] + offset
        return self._rb.storage[rows].select(*self._keys), owner  # not the replay buffer's own "index"

    def __getitem__(self, index: torch.Tensor | slice) -> TensorDict:
        """Trajectories ``index`` in the padded layout ``[n, H]``, exactly as they were given to :meth:`extend`."""
        idx = self._index(index)
        n, h = idx.numel(), self.horizon
        length = self.length[idx]
        real = torch.arange(h) < length[:, None]
        tail_absorbing = self.absorbing_tail[idx][:, None] & ~real
        steps, _ = self.steps(idx)
        out = TensorDict({}, batch_size=[n, h])
        for key in self._keys or []:
            value = steps.get(key)
            padded = value.new_zeros((n, h, *value.shape[1:]))
            padded[real] = value
            out.set(key, padded)
        out.set(MASK_KEY, real | tail_absorbing)
        out.set(ABSORBING_KEY, tail_absorbing)
        return out

    # ------------------------------------------------------------------ checkpointing
    def state_dict(self) -> dict[str, Any]:
        """The real steps (``[num_steps]``, not ``[n, H]``), each trajectory's start, length and tail."""
        return {
            "capacity": self._capacity,
            "steps": self.steps()[0].to_dict() if self.num_steps else {},
            "num_steps": self.num_steps,
            "start": self.start.clone(),
            "length": self.length.clone(),
            "absorbing_tail": self.absorbing_tail.clone(),
            "keys": [list(k) if isinstance(k, tuple) else k for k in (self._keys or [])],
        }

    def load_state_dict(self, state: dict[str, Any]) -> None:
        num_steps = int(state["num_steps"])
        length = state["length"].to(torch.int64)
        starts = torch.cumsum(length, 0) - length  # extend() stores the trajectories back to back
        if int(length.sum()) != num_steps or not torch.equal(state["start"].to(torch.int64), starts):
            raise ValueError(
                f"PackedTrajectories: the checkpoint's lengths add up to {int(length.sum())} steps, its storage holds "
                f"{num_steps}; the checkpoint is damaged."
            )
        self._capacity = max(int(state["capacity"]), num_steps, 1)
        self._rb = self._make_buffer(self._capacity)
        if num_steps:
            self._rb.extend(TensorDict(state["steps"], batch_size=[num_steps]))
        self.start = starts
        self.length = length.clone()
        self.absorbing_tail = state["absorbing_tail"].clone().bool()
        self._keys = [tuple(k) if isinstance(k, list) else k for k in state["keys"]] or None
