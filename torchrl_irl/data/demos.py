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
import math
import os
import shutil
import tempfile
from collections.abc import Callable, Sequence
from pathlib import Path

import torch
from tensordict import TensorDict, TensorDictBase
from torchrl.data import LazyTensorStorage, TensorDictReplayBuffer
from torchrl.data.replay_buffers import RandomSampler
from torchrl.envs import EnvBase, ExplorationType, set_exploration_type
from tqdm import tqdm

from torchrl_irl.data.convert import to_demos
from torchrl_irl.data.keys import DEMO_KEYS, EPISODE_KEY, METADATA_FILE, SPEC_FILE, STEP_KEY
from torchrl_irl.data.validate import check_batch_size, check_demo_env, spec_summary, validate_demos
from torchrl_irl.envs import env_id_of, make_env
from torchrl_irl.eval import evaluate
from torchrl_irl.integrity import load_memmap_safe, read_json, replace_directory, verify_manifest, write_manifest

logger = logging.getLogger(__name__)


__all__ = [
    "DEMO_KEYS",
    "EPISODE_KEY",
    "STEP_KEY",
    "check_scoring_returns",
    "collect_demos",
    "episode_returns",
    "terminated_episode_lengths",
    "load_demos",
    "num_episodes",
    "save_demos",
    "select_episodes",
    "subsample",
    "to_demo_format",
    "to_demos",
]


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
            episodes.append(to_demo_format(td, episode=ep))
    return torch.cat(episodes, 0)


def to_demo_format(td: TensorDictBase, *, episode: int | torch.Tensor, step: torch.Tensor | None = None) -> TensorDict:
    """The demo-set columns of a flat TED TensorDict ``[n]``: float32 observations, the action, ``episode`` (one id
    for all rows, or one per row) and ``step`` (default ``0..n-1``: one episode), the env reward and the flags."""
    n = td.shape[0]
    out = TensorDict(
        {
            "observation": td["observation"].to(torch.float32),
            "action": td["action"],
            EPISODE_KEY: torch.as_tensor(episode, dtype=torch.int64).expand(n).clone(),
            STEP_KEY: torch.arange(n, dtype=torch.int64) if step is None else step,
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


def terminated_episode_lengths(demos: TensorDictBase) -> torch.Tensor:
    """The length of each demonstration episode that ends in a termination (a fall, not a time limit), int64, in
    episode order; empty when none does (for reporting: whether the expert's own episodes terminate)."""
    ep = demos[EPISODE_KEY].reshape(-1)
    ids, inverse, counts = torch.unique(ep, return_inverse=True, return_counts=True)
    ended = torch.zeros(ids.numel(), dtype=torch.bool)
    ended[inverse[demos["next", "terminated"].reshape(-1).bool()]] = True
    return counts[ended].to(torch.int64)


def check_scoring_returns(meta: dict, where: str, *, fix: str) -> None:
    """Refuse returns whose expert is no better than random: they score every run by dividing by ``E - R <= 0``.

    Found where the metadata is written or loaded, not at a run's first evaluation (where
    :func:`~torchrl_irl.eval.normalized_score` would stop a recipe mid-run). Absent returns are not checked here.
    """
    expert, rnd = meta.get("expert_return_mean"), meta.get("random_return_mean")
    if expert is None or rnd is None:
        return
    if not (math.isfinite(float(expert)) and math.isfinite(float(rnd)) and float(expert) > float(rnd)):
        raise ValueError(
            f"{where}: expert_return_mean={expert} must exceed random_return_mean={rnd} (the returns that score 1 "
            f"and 0): this expert is no better than acting at random, so no run can be scored against it; {fix}"
        )


def save_demos(
    demos: TensorDictBase | Sequence[TensorDictBase],
    path: str | os.PathLike,
    *,
    env: EnvBase | str | None = None,
    spec: dict | None = None,
    metadata: dict | None = None,
    drop_incomplete: bool = False,
    validate: bool = True,
    random_episodes: int = 10,
    seed: int = 0,
) -> Path:
    """Write demonstrations as a TensorDict memmap directory, atomically (a crash leaves the old copy intact).

    ``demos`` is a demo set or anything :func:`to_demos` accepts (a rollout, a collector batch, a list of
    rollouts); it is converted and validated (structure: keys, dtypes, finiteness, whole episodes) *before*
    anything is written, so what is saved always loads with :func:`load_demos`.

    Keyword Args:
        env: the env the demos come from (an env id, or a TorchRL env made by :func:`~torchrl_irl.envs.make_env`).
            With it everything the recipes need is derived here: the spec summary and ``env_id``
            (``demo_spec.json``), the demos are validated against the env, and -- unless ``metadata`` is given --
            ``metadata.json`` gets the demos' own mean return as ``expert_return_mean`` and a seeded uniform-random
            policy's mean return over ``random_episodes`` episodes as ``random_return_mean``, so runs on these demos
            report expert-normalised scores.
        spec: the env's spec summary (+ ``env_id``), written as ``demo_spec.json`` (derived from ``env`` if given).
        metadata: optional ``{"expert_return_mean": ..., "random_return_mean": ...}`` written as
            ``metadata.json``, for expert-normalised scores in the recipes (``demo_path=``).
        random_episodes, seed: the random-policy baseline's episodes and seed (with ``env``).
        drop_incomplete: passed to :func:`to_demos`.
        validate: check the set before writing (default). ``False`` writes it as it is -- only to plant bad data
            in a test: :func:`load_demos` will refuse what fails validation.

    Raises:
        ValueError: the data cannot be made into whole TED episodes (the message says how to fix it).

    An ``integrity.json`` beside ``data/`` records every file's size and SHA-256; :func:`load_demos` checks it.
    """
    path = Path(path)
    if metadata is not None:
        missing = [k for k in ("expert_return_mean", "random_return_mean") if k not in metadata]
        if missing:
            raise ValueError(
                f"metadata for {path}: keys {missing} missing; expected expert_return_mean and random_return_mean "
                "(the returns that score 1 and 0), or metadata=None to report raw returns."
            )
        check_scoring_returns(
            metadata,
            f"metadata for {path}",
            fix="pass the expert's and a random policy's mean returns, or metadata=None to report raw returns.",
        )
    demos = to_demos(demos, drop_incomplete=drop_incomplete, source=str(path))
    if env is not None:
        env, spec, metadata = _from_env(env, demos, path, spec, metadata, random_episodes, seed)
    if validate:
        demos = validate_demos(demos, source=str(path), env=env)
    path.parent.mkdir(parents=True, exist_ok=True)
    stage = Path(tempfile.mkdtemp(dir=path.parent, prefix=f".{path.name}.stage-"))
    try:
        demos.detach().cpu().memmap_(stage / "data")
        if spec is not None:
            (stage / SPEC_FILE).write_text(json.dumps(spec, indent=2, sort_keys=True))
        if metadata is not None:
            (stage / METADATA_FILE).write_text(json.dumps(metadata, indent=2, sort_keys=True))
        write_manifest(stage)  # sizes + SHA-256 of every file, checked by load_demos
        replace_directory(stage, path)
    finally:
        if stage.exists():
            shutil.rmtree(stage)
    return path


def _from_env(
    env: EnvBase | str,
    demos: TensorDictBase,
    path: Path,
    spec: dict | None,
    metadata: dict | None,
    random_episodes: int,
    seed: int,
) -> tuple[EnvBase, dict, dict | None]:
    """The env, spec and scoring metadata :func:`save_demos` derives from ``env=`` (given values win)."""
    env_id = env if isinstance(env, str) else env_id_of(env)
    if env_id is None:
        raise ValueError(
            f"save_demos({path}): cannot tell the env id of {type(env).__name__}; pass env='<gymnasium id>' (or "
            "'dm_control/<domain>-<task>') or an env made by torchrl_irl.envs.make_env."
        )
    env = make_env(env_id) if isinstance(env, str) else env
    spec = spec if spec is not None else {**spec_summary(env), "env_id": env_id}
    if metadata is None:
        returns = episode_returns(demos)
        baseline = evaluate(None, env, num_episodes=random_episodes, seed=seed)
        metadata = {
            "env_id": env_id,
            "expert_return_mean": float(returns.mean()),
            "expert_return_source": f"the mean return of the {returns.numel()} saved episodes",
            "random_return_mean": baseline.mean_return,
            "random_return_std": baseline.std_return,
            "random_return_source": f"uniform-random policy, {random_episodes} episodes, seed {seed}",
        }
        if not metadata["expert_return_mean"] > baseline.mean_return:
            logger.warning(
                "save_demos(%s): the demos' mean return %.1f is no better than a random policy's %.1f on %s: no "
                "metadata.json is written, runs on these demos report raw returns.",
                path,
                metadata["expert_return_mean"],
                baseline.mean_return,
                env_id,
            )
            return env, spec, None
        logger.info(
            "save_demos(%s): %s, demos' return %.1f, random policy %.1f",
            path,
            env_id,
            metadata["expert_return_mean"],
            baseline.mean_return,
        )
    return env, spec, metadata


def load_demos(
    path: str | os.PathLike, *, validate: bool = True, env_id: str | None = None, spec: dict | None = None
) -> TensorDict:
    """Load a demo set saved by :func:`save_demos` into memory.

    With ``validate=True`` the structural checks of :func:`~torchrl_irl.data.validate_demos` that need no env
    run at load time (keys, shapes, dtypes, finiteness, episode boundaries).

    Every file is first checked against the set's ``integrity.json`` (sizes and SHA-256), then the memmaps are
    read with pickle refused and copied into RAM (the files stay untouched). With ``env_id`` (and ``spec``),
    the env id (and spec) stored in ``demo_spec.json`` must match (:func:`~torchrl_irl.data.validate.check_demo_env`).

    Raises:
        FileNotFoundError: no set at ``path``.
        IntegrityError: a file is truncated, altered, missing or planted, holds pickled content, or its JSON
            metadata is garbage; the message names the file.
    """
    path = Path(path)
    data = path / "data"
    if not data.exists():
        raise FileNotFoundError(
            f"demos: no demonstration set at {path} (expected a memmap directory {data}). "
            "Write one with torchrl_irl.data.save_demos or recipes/expert/train.py."
        )
    fix = (
        f"Do not train on it: restore {path} (a shipped set: git checkout assets/; re-export an expert with "
        "recipes/expert/train.py) or save your demos again with torchrl_irl.data.save_demos. Only for a set you "
        f"trust and that predates the manifests: torchrl_irl.integrity.write_manifest({str(path)!r})."
    )
    verify_manifest(path, fix=fix)
    if env_id is not None:
        check_demo_env(load_demo_spec(path), env_id, spec, source=str(path / SPEC_FILE))
    td = load_memmap_safe(data, fix=fix)
    if validate:
        td = validate_demos(td, source=str(path))
    return td


def load_demo_spec(path: str | os.PathLike) -> dict | None:
    f = Path(path) / SPEC_FILE
    return read_json(f, what="demo spec", fix="Restore it or save the demos again.") if f.exists() else None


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
