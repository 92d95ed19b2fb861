"""Expert demonstrations as TorchRL TED TensorDicts, stored as memmap directories (no pickle).

A demonstration set is a flat TensorDict of transitions with batch size ``[N]``::

    observation                 float32 [N, obs_dim]   raw, unnormalised
    action                      [N, *action_shape]     float32 (continuous) or int64/one-hot (discrete)
    episode                     int64   [N]            0, 1, 2, ... in order
    step                        int64   [N]            index of the transition inside its episode
    ("next", "observation")     float32 [N, obs_dim]
    ("next", "reward")          float32 [N, 1]         the env's reward (never read by IRL learners)
    ("next", "done")            bool    [N, 1]         terminated | truncated
    ("next", "terminated")      bool    [N, 1]
    ("next", "truncated")       bool    [N, 1]

Each episode's last transition has ``done`` set (by termination or by the time limit).

Any TED TensorDict a TorchRL rollout or collector produces becomes such a set with :func:`to_demos` (episode
and step ids derived from ``done`` when absent; a list of rollouts is concatenated); :func:`save_demos`
calls it, so ``save_demos(env.rollout(...), path)`` writes a set :func:`load_demos` reads back.

A user's own demonstration directory (what ``demo_path=`` of every recipe reads)::

    my_demos/
        data/            the TED memmap written by save_demos (required)
        demo_spec.json   env id and specs (optional; written by save_demos(..., spec=...))
        metadata.json    optional: {"expert_return_mean": R_expert, "random_return_mean": R_random};
                         without it a recipe reports the raw return (no expert-normalised score)
"""

from __future__ import annotations

import json
import logging
import os
import shutil
import tempfile
from collections.abc import Callable, Sequence
from pathlib import Path

import torch
from tensordict import TensorDict, TensorDictBase
from torchrl.envs import EnvBase, ExplorationType, set_exploration_type
from tqdm import tqdm

logger = logging.getLogger(__name__)

EPISODE_KEY = "episode"
STEP_KEY = "step"
DEMO_KEYS = (
    "observation",
    "action",
    EPISODE_KEY,
    STEP_KEY,
    ("next", "observation"),
    ("next", "reward"),
    ("next", "done"),
    ("next", "terminated"),
    ("next", "truncated"),
)
SPEC_FILE = "demo_spec.json"
METADATA_FILE = "metadata.json"

__all__ = [
    "DEMO_KEYS",
    "EPISODE_KEY",
    "STEP_KEY",
    "collect_demos",
    "episode_returns",
    "load_demos",
    "num_episodes",
    "save_demos",
    "select_episodes",
    "subsample",
    "to_demos",
]

_warned_casts: set[tuple[str, str]] = set()


def warn_cast_once(key: str, dtype: torch.dtype, detail: str = "") -> None:
    """Log a dtype cast once per (key, dtype) in this process (casts are never silent, never repeated)."""
    if (key, str(dtype)) in _warned_casts:
        return
    _warned_casts.add((key, str(dtype)))
    logger.warning("demos: key %s has dtype %s; cast to float32%s.", key, dtype, detail)


@torch.no_grad()
def collect_demos(
    policy: Callable[[TensorDictBase], TensorDictBase] | None,
    env: EnvBase,
    num_episodes: int,
    *,
    max_steps: int = 100_000,
    exploration: ExplorationType = ExplorationType.DETERMINISTIC,
    seed: int | None = None,
    progress: bool = True,
) -> TensorDict:
    """Roll ``policy`` in ``env`` for ``num_episodes`` full episodes and return them as one flat TED set."""
    if num_episodes < 1:
        raise ValueError(f"num_episodes: expected >= 1, got {num_episodes}.")
    if seed is not None:
        env.set_seed(seed)
    episodes = []
    with set_exploration_type(exploration):
        for ep in tqdm(range(num_episodes), desc="collecting demos", disable=not progress):
            td = env.rollout(max_steps, policy, break_when_any_done=True)
            if not td[-1]["next", "done"].all():
                raise RuntimeError(
                    f"episode {ep} did not end within max_steps={max_steps}; raise max_steps or add a time limit."
                )
            episodes.append(_to_demo_format(td, ep))
    return torch.cat(episodes, 0)


def _to_demo_format(td: TensorDictBase, episode: int) -> TensorDict:
    n = td.shape[0]
    out = TensorDict(
        {
            "observation": td["observation"].to(torch.float32),
            "action": td["action"],
            EPISODE_KEY: torch.full((n,), episode, dtype=torch.int64),
            STEP_KEY: torch.arange(n, dtype=torch.int64),
            "next": TensorDict(
                {
                    "observation": td["next", "observation"].to(torch.float32),
                    "reward": td["next", "reward"].to(torch.float32),
                    "done": td["next", "done"],
                    "terminated": td["next", "terminated"],
                    "truncated": td["next", "truncated"],
                },
                batch_size=[n],
            ),
        },
        batch_size=[n],
    )
    return out.detach()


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
        >>> demos.shape, num_episodes(demos)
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


def num_episodes(demos: TensorDictBase) -> int:
    if demos.shape[0] == 0:
        return 0
    return int(torch.unique(demos[EPISODE_KEY]).numel())


def episode_returns(demos: TensorDictBase) -> torch.Tensor:
    """Sum of env rewards per episode (for reporting only; IRL learners never read it)."""
    ep = demos[EPISODE_KEY]
    ids, inverse = torch.unique(ep, return_inverse=True)
    out = torch.zeros(ids.numel(), dtype=torch.float64)
    out.index_add_(0, inverse, demos["next", "reward"].reshape(-1).to(torch.float64))
    return out


def save_demos(
    demos: TensorDictBase | Sequence[TensorDictBase],
    path: str | os.PathLike,
    *,
    spec: dict | None = None,
    metadata: dict | None = None,
    drop_incomplete: bool = False,
) -> Path:
    """Write demonstrations as a TensorDict memmap directory, atomically (a crash leaves the old copy intact).

    ``demos`` is a demo set or anything :func:`to_demos` accepts (a rollout, a collector batch, a list of
    rollouts); it is converted and validated (structure: keys, dtypes, finiteness, whole episodes) *before*
    anything is written, so what is saved always loads with :func:`load_demos`.

    Keyword Args:
        spec: the env's spec summary (+ ``env_id``), written as ``demo_spec.json``.
        metadata: optional ``{"expert_return_mean": ..., "random_return_mean": ...}`` written as
            ``metadata.json``, for expert-normalised scores in the recipes (``demo_path=``).
        drop_incomplete: passed to :func:`to_demos`.

    Raises:
        ValueError: the data cannot be made into whole TED episodes (the message says how to fix it).
    """
    from torchrl_irl.data.validate import validate_demos

    path = Path(path)
    if metadata is not None:
        missing = [k for k in ("expert_return_mean", "random_return_mean") if k not in metadata]
        if missing:
            raise ValueError(
                f"metadata for {path}: keys {missing} missing; expected expert_return_mean and random_return_mean "
                "(the returns that score 1 and 0), or metadata=None to report raw returns."
            )
    demos = to_demos(demos, drop_incomplete=drop_incomplete, source=str(path))
    demos = validate_demos(demos, source=str(path))
    path.parent.mkdir(parents=True, exist_ok=True)
    stage = Path(tempfile.mkdtemp(dir=path.parent, prefix=f".{path.name}.stage-"))
    try:
        demos.detach().cpu().memmap_(stage / "data")
        if spec is not None:
            (stage / SPEC_FILE).write_text(json.dumps(spec, indent=2, sort_keys=True))
        if metadata is not None:
            (stage / METADATA_FILE).write_text(json.dumps(metadata, indent=2, sort_keys=True))
        if path.exists():
            old = path.with_name(f".{path.name}.old")
            if old.exists():
                shutil.rmtree(old)
            os.replace(path, old)
            os.replace(stage, path)
            shutil.rmtree(old)
        else:
            os.replace(stage, path)
    finally:
        if stage.exists():
            shutil.rmtree(stage)
    return path


def load_demos(path: str | os.PathLike, *, validate: bool = True) -> TensorDict:
    """Load a demo set saved by :func:`save_demos` into memory.

    With ``validate=True`` the structural checks of :func:`~torchrl_irl.data.validate_demos` that need no env
    run at load time (keys, shapes, dtypes, finiteness, episode boundaries).
    """
    path = Path(path)
    data = path / "data"
    if not data.exists():
        raise FileNotFoundError(
            f"demos: no demonstration set at {path} (expected a memmap directory {data}). "
            "Write one with torchrl_irl.data.save_demos or recipes/expert/train.py."
        )
    td = TensorDict.load_memmap(data).clone()  # into RAM; the files stay untouched
    if validate:
        from torchrl_irl.data.validate import validate_demos

        td = validate_demos(td, source=str(path))
    return td


def load_demo_spec(path: str | os.PathLike) -> dict | None:
    f = Path(path) / SPEC_FILE
    return json.loads(f.read_text()) if f.exists() else None


def select_episodes(demos: TensorDictBase, n: int) -> TensorDictBase:
    """The first ``n`` episodes (in stored order)."""
    have = num_episodes(demos)
    if n < 1 or n > have:
        raise ValueError(f"num_demos: expected 1 <= num_demos <= {have} (episodes in the set), got {n}.")
    ids = torch.unique(demos[EPISODE_KEY])[:n]
    return demos[torch.isin(demos[EPISODE_KEY], ids)]


def subsample(
    demos: TensorDictBase, every: int, *, offset: int | None = None, generator: torch.Generator | None = None
) -> TensorDictBase:
    """Keep every ``every``-th transition of each episode (the GAIL paper keeps every 20th pair).

    The start offset inside each episode is random (one per episode, from ``generator``) unless ``offset`` is
    given, so that the kept pairs are not always the first steps of each episode.
    """
    if every < 1:
        raise ValueError(f"subsample every: expected >= 1, got {every}.")
    if every == 1:
        return demos
    ep = demos[EPISODE_KEY]
    ids, inverse = torch.unique(ep, return_inverse=True)
    if offset is None:
        offsets = torch.randint(0, every, (ids.numel(),), generator=generator)
    else:
        offsets = torch.full((ids.numel(),), int(offset) % every)
    keep = (demos[STEP_KEY] - offsets[inverse]) % every == 0
    return demos[keep]


def demo_replay_buffer(
    demos: TensorDictBase,
    batch_size: int,
    *,
    obs_norm=None,
    prefetch: int | None = None,
):
    """A TorchRL replay buffer over ``demos`` that samples ``batch_size`` transitions uniformly.

    Args:
        demos: a flat TED demonstration set (validated).
        batch_size: transitions per sample; must not exceed the set's size.

    Keyword Args:
        obs_norm: :class:`~torchrl_irl.envs.ObsNormStats`; when given, ``observation_norm`` (root and next) is
            written once, here, with the same frozen statistics the agent's env uses.

    Raises:
        DemoValidationError: ``batch_size`` exceeds the number of transitions.
    """
    from torchrl.data import LazyTensorStorage, TensorDictReplayBuffer
    from torchrl.data.replay_buffers import RandomSampler

    from torchrl_irl.data.validate import check_batch_size

    check_batch_size(demos, batch_size)
    demos = demos.clone()
    if obs_norm is not None:
        obs_norm.apply(demos)
    rb = TensorDictReplayBuffer(
        storage=LazyTensorStorage(demos.shape[0]),
        sampler=RandomSampler(),
        batch_size=batch_size,
        prefetch=prefetch,
    )
    rb.extend(demos)
    return rb
