"""TorchRL rollouts and collector batches -> flat TED demonstration sets (the layout of :mod:`torchrl_irl.data.demos`).

:func:`to_demos` is re-exported by :mod:`torchrl_irl.data`; validation and saving call it on data without
``episode`` ids, so any TED TensorDict a TorchRL rollout or collector produces is accepted (or refused with the fix).
"""

from __future__ import annotations

import logging
from collections.abc import Sequence

import torch
from tensordict import TensorDict, TensorDictBase

from torchrl_irl.data.keys import DEMO_KEYS, EPISODE_KEY, STEP_KEY

logger = logging.getLogger(__name__)

__all__ = ["to_demos", "warn_cast_once"]

_warned_casts: set[tuple[str, str]] = set()


def warn_cast_once(key: str, dtype: torch.dtype, detail: str = "") -> None:
    """Log a dtype cast once per (key, dtype) in this process (casts are never silent, never repeated)."""
    if (key, str(dtype)) in _warned_casts:
        return
    _warned_casts.add((key, str(dtype)))
    logger.warning("demos: key %s has dtype %s; cast to float32%s.", key, dtype, detail)


def _done_flags(td: TensorDictBase, source: str) -> torch.Tensor:
    keys = set(td.keys(include_nested=True, leaves_only=True))
    if ("next", "done") in keys:
        return td.get(("next", "done")).reshape(*td.batch_size).bool()
    if ("next", "terminated") in keys and ("next", "truncated") in keys:
        term, trunc = td.get(("next", "terminated")), td.get(("next", "truncated"))
        return (term.bool() | trunc.bool()).reshape(*td.batch_size)
    raise ValueError(
        f"{source}: cannot tell where episodes end: neither ('next', 'done') nor both ('next', 'terminated') and "
        "('next', 'truncated') are present. Collect with a TorchRL env (env.rollout or a Collector), which writes "
        "them."
    )


def _row_to_demos(td: TensorDictBase, first_episode: int, *, drop_incomplete: bool, source: str) -> TensorDict:
    """One trajectory ``[T]`` (possibly several episodes, auto-reset between them) in the demo layout."""
    n = td.shape[0]
    done = _done_flags(td, source)
    # episode index of each step: the number of episode ends before it
    ends_before = torch.zeros(n, dtype=torch.int64)
    ends_before[1:] = torch.cumsum(done[:-1].to(torch.int64), 0)
    starts = torch.ones(n, dtype=torch.bool)
    starts[1:] = done[:-1]
    start_index = torch.cummax(torch.where(starts, torch.arange(n), torch.zeros(n, dtype=torch.int64)), 0).values
    step = torch.arange(n) - start_index
    keep = torch.ones(n, dtype=torch.bool)
    problems = []
    if not bool(done[-1]):
        problems.append(f"its last episode ends at step {n - 1} without ('next', 'done')")
        keep &= ends_before != ends_before[-1]
    step_count = td.get("step_count", None)
    if step_count is not None and int(step_count.reshape(n)[0]) != 0:
        # a collector batch that starts in the middle of an episode: its first episode is a fragment
        problems.append(f"its first episode starts at step_count {int(step_count.reshape(n)[0])}, not 0")
        keep &= ends_before != 0
        step = step + torch.where(ends_before == 0, step_count.reshape(n)[0].to(torch.int64), 0)
    if problems and not drop_incomplete:
        raise ValueError(
            f"{source}: {'; '.join(problems)}: demonstrations must be whole episodes (terminated or truncated). "
            "Roll out until done (env.rollout(max_steps, policy) with max_steps >= the time limit), or pass "
            "drop_incomplete=True to keep the whole episodes only."
        )
    if problems:
        logger.warning("%s: %s; dropped (drop_incomplete=True).", source, "; ".join(problems))
    if not keep.any():
        raise ValueError(f"{source}: no whole episode left ({'; '.join(problems)}); roll out for longer.")
    ids = ends_before[keep]
    _, ids = torch.unique(ids, return_inverse=True)
    fields = {
        "observation": td.get("observation")[keep],
        "action": td.get("action")[keep],
        EPISODE_KEY: ids + first_episode,
        STEP_KEY: step[keep],
    }
    nxt = {"observation": td.get(("next", "observation"))[keep], "done": done[keep].reshape(-1, 1)}
    for key in ("reward", "terminated", "truncated"):
        value = td.get(("next", key), None)
        if value is not None:
            nxt[key] = value[keep]
    kept = int(keep.sum())
    return TensorDict({**fields, "next": TensorDict(nxt, batch_size=[kept])}, batch_size=[kept])


def _cast_observations(demos: TensorDict, source: str) -> TensorDict:
    for key in ("observation", ("next", "observation")):
        x = demos.get(key)
        if x.dtype != torch.float32 and (x.is_floating_point() or x.dtype in (torch.int32, torch.int64)):
            y = x.to(torch.float32)
            err = float((y.to(torch.float64) - x.to(torch.float64)).abs().max()) if x.numel() else 0.0
            warn_cast_once(str(key), x.dtype, f" (largest rounding error {err:.3g}; the envs of make_env are float32)")
            demos.set(key, y)
    return demos


def to_demos(
    data: TensorDictBase | Sequence[TensorDictBase],
    *,
    drop_incomplete: bool = False,
    cast_observations: bool = True,
    source: str = "rollout",
) -> TensorDict:
    """Turn TorchRL rollouts or collector batches into a flat TED demonstration set (the layout above).

    ``data`` is one TED TensorDict -- ``env.rollout(...)`` (``[T]``), a batched env's rollout or a collector
    batch (``[num_envs, T]``), an already flat set with ``episode`` ids -- or a list of them. Episode and step
    ids are derived from ``("next","done")`` (or ``terminated | truncated``) where absent, numbered in order
    across the list; other keys (policy outputs, ``collector``, normalised observations) are dropped.
    Observations become float32 (the dtype of :func:`~torchrl_irl.envs.make_env`'s envs) with a one-time
    warning giving the largest rounding error; the input is never modified.

    Keyword Args:
        drop_incomplete: keep only whole episodes, dropping a trailing episode that has not ended (and, with a
            ``step_count`` key, a leading one that started before the batch) with a warning. Default False:
            such fragments are an error.
        cast_observations: cast observations to float32 (default); ``False`` keeps their dtype (then
            :func:`~torchrl_irl.data.validate_demos` casts only when lossless).
        source: a name used in messages.

    Raises:
        ValueError: episode ends cannot be told apart, an episode is incomplete, or the list is empty.

    Examples:
        >>> from torchrl_irl.envs import make_env
        >>> env = make_env("Pendulum-v1", seed=0)
        >>> demos = to_demos([env.rollout(200), env.rollout(200)])   # two whole episodes (time limit 200)
        >>> demos.shape, int(demos["episode"].max()) + 1
        (torch.Size([400]), 2)
    """
    if isinstance(data, TensorDictBase):
        items = [data]
    else:
        items = list(data)
        if not items:
            raise ValueError(f"{source}: expected a TED TensorDict or a non-empty list of them, got an empty list.")
    parts, next_episode = [], 0
    for i, td in enumerate(items):
        where = source if len(items) == 1 else f"{source}[{i}]"
        if not isinstance(td, TensorDictBase):
            raise TypeError(f"{where}: expected a TensorDict (a TorchRL rollout), got {type(td).__name__}.")
        for key in ("observation", "action", ("next", "observation")):
            if key not in td.keys(include_nested=True):
                raise ValueError(
                    f"{where}: required key {key!r} is missing (have {sorted(map(str, td.keys(True, True)))}). "
                    "Demonstrations are TED transitions as TorchRL's env.rollout and collectors write them."
                )
        if td.batch_dims == 1 and EPISODE_KEY in td.keys():
            flat = td.select(*[k for k in DEMO_KEYS if k in td.keys(include_nested=True)]).clone()
            _, ids = torch.unique(flat.get(EPISODE_KEY), return_inverse=True)
            flat.set(EPISODE_KEY, ids.reshape(-1) + next_episode)
            if STEP_KEY not in flat.keys():
                first = torch.ones(ids.shape[0], dtype=torch.bool)
                first[1:] = ids[1:] != ids[:-1]
                idx = torch.arange(ids.shape[0])
                flat.set(STEP_KEY, idx - torch.cummax(torch.where(first, idx, 0), 0).values)
            if ("next", "done") not in flat.keys(include_nested=True):
                flat.set(("next", "done"), _done_flags(td, where).reshape(-1, 1))
            parts.append(flat)
            next_episode += int(ids.max()) + 1 if ids.numel() else 0
            continue
        if td.batch_dims == 0:
            raise ValueError(f"{where}: expected a batch of transitions (batch size [T] or [B, T]), got [].")
        rows = td.reshape(-1, td.shape[-1]) if td.batch_dims > 1 else td.unsqueeze(0)
        for r in range(rows.shape[0]):
            row_where = where if rows.shape[0] == 1 else f"{where} (row {r})"
            part = _row_to_demos(rows[r], next_episode, drop_incomplete=drop_incomplete, source=row_where)
            parts.append(part)
            next_episode = int(part.get(EPISODE_KEY).max()) + 1
    out = torch.cat(parts, 0) if len(parts) > 1 else parts[0]
    out = out.detach()
    return _cast_observations(out, source) if cast_observations else out
