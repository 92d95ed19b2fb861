"""Demonstration sets larger than memory: written chunk by chunk, read in place from their memmap files.

:func:`~torchrl_irl.data.demos.save_demos` / :func:`~torchrl_irl.data.demos.load_demos` hold the whole set in
RAM. For sets of millions of transitions use, in the same on-disk format (a TensorDict memmap directory
``<path>/data``, readable by ``load_demos`` too):

* :func:`save_demos_chunked` -- write any number of transitions from an iterable of chunks; only one chunk is
  ever in memory, and the set appears atomically when complete;
* :func:`open_demos` -- a TensorDict whose leaves are the memmap files themselves (no copy): indexing a batch of
  rows reads those rows only. Validation (:func:`~torchrl_irl.data.validate_demos`) runs chunk by chunk, each
  chunk cut at an episode boundary;
* :func:`obs_norm_from_demos` -- the frozen observation statistics, accumulated chunk by chunk (float64);
* :func:`add_normalized_observations` -- ``observation_norm`` (root and next) written as new memmap files beside
  the set, chunk by chunk, so learners that sample the demos (BC, the GAIL/AIRL discriminators) read it in place.

Resident memory: the operating system keeps the pages a learner has read in its page cache (shared, reclaimable,
counted as ``RssFile``); the process's own anonymous memory (``RssAnon``) does not grow with the set's size.
``benchmarks/big_demos.py`` measures both on a 1M-transition set.
"""

from __future__ import annotations

import logging
import os
import shutil
import tempfile
from collections.abc import Iterable
from pathlib import Path

import torch
from tensordict import MemoryMappedTensor, TensorDict, TensorDictBase

from torchrl_irl.data.keys import EPISODE_KEY
from torchrl_irl.data.validate import DemoValidationError, validate_demos
from torchrl_irl.envs import NORM_KEY, ObsNormStats
from torchrl_irl.integrity import open_memmap_safe, replace_directory, verify_manifest, write_manifest

logger = logging.getLogger(__name__)

__all__ = ["add_normalized_observations", "episode_chunks", "obs_norm_from_demos", "open_demos", "save_demos_chunked"]

DEFAULT_CHUNK = 65_536


def _plain(x: torch.Tensor) -> torch.Tensor:
    """The same storage (the mapped file) as a plain ``torch.Tensor``, for chunk-by-chunk passes.

    Measured (benchmarks/big_demos.py): one statistics pass over 1M rows sliced through the ``MemoryMappedTensor``
    subclass left ~40 MB of process memory behind; through a plain view of the same pages, none.
    """
    return x.as_subclass(torch.Tensor)


def save_demos_chunked(chunks: Iterable[TensorDictBase], path: str | os.PathLike, *, num_transitions: int) -> Path:
    """Write ``num_transitions`` transitions, given as consecutive chunks, to a demo memmap directory at ``path``.

    The files are allocated once at their full size and each chunk is copied into place, so memory holds one chunk
    at a time. The set is staged beside ``path`` and moved into place only when all ``num_transitions`` rows are
    written (an interrupted write leaves no partial set at ``path``).

    Raises:
        ValueError: the chunks hold more or fewer rows than ``num_transitions``, or are not flat.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    stage = Path(tempfile.mkdtemp(dir=path.parent, prefix=f".{path.name}.stage-"))
    try:
        out, written = None, 0
        for chunk in chunks:
            if chunk.batch_dims != 1:
                raise ValueError(f"chunks: expected flat [n] TensorDicts, got batch size {list(chunk.batch_size)}.")
            n = chunk.shape[0]
            if written + n > num_transitions:
                raise ValueError(f"chunks: more than num_transitions={num_transitions} rows (at least {written + n}).")
            if out is None:  # allocate every file at its full size from the first chunk's keys, shapes and dtypes
                out = chunk[:1].detach().cpu().expand(num_transitions).memmap_like(stage / "data")
            out[written : written + n] = chunk.detach().cpu()
            written += n
        if written != num_transitions:
            raise ValueError(f"chunks: {written} rows written, expected num_transitions={num_transitions}.")
        del out
        write_manifest(stage)  # sizes + SHA-256 of every file, checked by open_demos and load_demos
        replace_directory(stage, path)
    finally:
        if stage.exists():
            shutil.rmtree(stage)
    return path


def episode_chunks(demos: TensorDictBase, chunk_size: int = DEFAULT_CHUNK) -> list[tuple[int, int]]:
    """``(start, stop)`` row ranges of about ``chunk_size`` rows, each cut after an episode's last transition.

    Reads only the ``episode`` column. A chunk grows past ``chunk_size`` when one episode is longer.
    """
    n = demos.shape[0]
    ep = demos.get(EPISODE_KEY).reshape(-1)
    ends = (torch.nonzero(ep[1:] != ep[:-1]).reshape(-1) + 1).tolist() + [n]  # first row of the next episode
    out, start = [], 0
    for end in ends:
        if end - start >= chunk_size or end == n:
            out.append((start, end))
            start = end
    return out


def open_demos(
    path: str | os.PathLike, *, validate: bool = True, env=None, chunk_size: int = DEFAULT_CHUNK
) -> TensorDict:
    """Open a demo memmap directory in place: the returned TensorDict's leaves are the files, nothing is copied.

    Args:
        path: a directory written by :func:`save_demos_chunked` or :func:`~torchrl_irl.data.demos.save_demos`.

    Keyword Args:
        validate: run :func:`~torchrl_irl.data.validate_demos` on every chunk (cut at episode boundaries), with
            ``env`` if given. Bounds checks then apply per chunk.
        env: the env the demos will be used with (observation and action specs are checked).
        chunk_size: rows per validation chunk.

    Raises:
        FileNotFoundError: no memmap directory at ``path``.
        IntegrityError: a file is truncated, altered, missing or planted, or holds pickled content.
        DemoValidationError: a chunk fails validation (the message names the rows).
    """
    path = Path(path)
    data = path / "data"
    if not data.exists():
        raise FileNotFoundError(
            f"demos: no demonstration set at {path} (expected a memmap directory {data}). "
            "Write one with torchrl_irl.data.memmap.save_demos_chunked or torchrl_irl.data.save_demos."
        )
    fix = (
        f"Do not train on it: write the set again with save_demos_chunked, or, only for a set you trust that "
        f"predates the manifests, torchrl_irl.integrity.write_manifest({str(path)!r})."
    )
    verify_manifest(path, fix=fix)  # one hashing pass over the files (~0.5 s per 175 MB here), no copy kept
    demos = open_memmap_safe(data, fix=fix)
    if validate:
        if demos.batch_dims != 1 or demos.shape[0] == 0:
            validate_demos(demos, source=str(path))  # raises the specific message
        for start, stop in episode_chunks(demos, chunk_size):
            validate_demos(demos[start:stop], env=env, source=f"{path} [rows {start}:{stop}]")
    return demos


def obs_norm_from_demos(
    demos: TensorDictBase, *, chunk_size: int = DEFAULT_CHUNK, min_scale: float = 1e-2
) -> ObsNormStats:
    """:meth:`ObsNormStats.from_observations` of ``demos["observation"]``, accumulated chunk by chunk in float64.

    Same statistics (mean, unbiased std clamped at ``min_scale``) without holding the observations in memory.
    """
    n = demos.shape[0]
    if n < 2:
        raise DemoValidationError(f"observation statistics need >= 2 transitions, the set holds {n}.")
    obs = _plain(demos.get("observation"))
    total = sum(obs[i : i + chunk_size].sum(0, dtype=torch.float64) for i in range(0, n, chunk_size))
    mean = total / n
    mean32 = mean.to(torch.float32)
    # float32 deviations, float64 sums: one float32 chunk-sized temporary at a time
    sq = sum(
        torch.square(obs[i : i + chunk_size] - mean32).sum(0, dtype=torch.float64) for i in range(0, n, chunk_size)
    )
    std = (sq / (n - 1)).sqrt()
    return ObsNormStats(loc=mean.to(torch.float32), scale=std.to(torch.float32).clamp_min(min_scale))


def add_normalized_observations(
    demos: TensorDictBase,
    obs_norm: ObsNormStats,
    directory: str | os.PathLike,
    *,
    chunk_size: int = DEFAULT_CHUNK,
) -> TensorDictBase:
    """Write ``observation_norm`` and ``("next", "observation_norm")`` as memmap files in ``directory``, chunk by
    chunk, and return ``demos`` (unlocked) holding them: the keys :meth:`ObsNormStats.apply` writes, on disk.

    ``directory`` is a scratch place (e.g. the run directory); the demo set's own files are not modified.
    """
    directory = Path(directory)
    directory.mkdir(parents=True, exist_ok=True)
    n = demos.shape[0]
    demos = demos.unlock_()
    for prefix, name in (((), "observation_norm"), (("next",), "next_observation_norm")):
        obs = _plain(demos.get((*prefix, "observation")))
        out = MemoryMappedTensor.empty(obs.shape, dtype=torch.float32, filename=directory / f"{name}.memmap")
        buf = torch.empty(min(chunk_size, n), *obs.shape[1:], dtype=torch.float32)  # reused: no per-chunk allocation
        for start in range(0, n, chunk_size):
            part = buf[: min(chunk_size, n - start)]
            torch.sub(obs[start : start + chunk_size], obs_norm.loc, out=part).div_(obs_norm.scale)
            out[start : start + chunk_size] = part
        demos.set((*prefix, NORM_KEY), out)
    return demos
