"""Replay buffers in checkpoints: the filled rows as plain tensors, the rest as JSON; nothing pickled.

TorchRL's ``ReplayBuffer.dumps`` writes the whole storage (``capacity`` rows, the unfilled ones holding whatever the
allocator left there), a ``prefetch.pkl`` it unpickles on load and a ``transform.t`` it reads with ``torch.load``
without pinning ``weights_only`` (so ``TORCH_FORCE_NO_WEIGHTS_ONLY_LOAD=1`` turns it into a full unpickle).
:class:`ReplayBufferAdapter` writes instead, below the component directory:

* ``rows/``: a TensorDict memmap of the storage's filled rows ``[0, len)`` (positions kept: a row's index is its
  storage slot), so a checkpoint grows with the transitions collected, not with the capacity, and two runs of
  one command write the same bytes;
* ``transform/``: the sample-time transform's state dict in TorchRL's tensor + JSON state-dict format (when it has
  one), ``rng/`` the buffer's own generator (when it has one);
* ``replay.json``: capacity, length, the writer's cursor and write count, batch size, sample counters.

Loading reads ``replay.json`` first and checks every number against the buffer it restores into (capacity equal to
the configured one, length and cursor within it, row files of the declared shape) before anything is allocated,
then fills a buffer of the configured capacity. A checkpoint in the previous format (TorchRL's dump, adapter
``torchrl.dump_load``) is converted on load by the same reader: its storage memmap is opened read-only with pickle
refused, ``prefetch.pkl`` must be plain data with an empty queue (it is parsed, never unpickled by TorchRL) and
``transform.t`` is read with ``weights_only=True`` pinned.
"""

from __future__ import annotations

import json
import logging
import os
import pickle
import tempfile
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import torch
from tensordict import TensorDict
from torchrl.checkpoint import CheckpointAdapter, DumpLoadCheckpointAdapter, StateDictCheckpointAdapter
from torchrl.data import ReplayBuffer
from torchrl.data.replay_buffers.samplers import RandomSampler
from torchrl.data.replay_buffers.storages import TensorStorage
from torchrl.data.replay_buffers.writers import RoundRobinWriter

from torchrl_irl.integrity import IntegrityError, is_plain_data_pickle, open_memmap_safe, read_json

logger = logging.getLogger(__name__)

__all__ = ["LEGACY_REPLAY_ADAPTER", "REPLAY_ADAPTER", "ReplayBufferAdapter", "check_supported", "replay_state_path"]

REPLAY_ADAPTER = "torchrl_irl.replay_buffer"
LEGACY_REPLAY_ADAPTER = DumpLoadCheckpointAdapter.adapter_id
STATE_FILE = "replay.json"
ROWS_DIR = "rows"
TRANSFORM_DIR = "transform"
RNG_DIR = "rng"
_FORMAT = "torchrl_irl.replay_buffer"
_VERSION = 1
_FIX = "The checkpoint is not used; resume falls back to an older intact one, or start afresh (overwrite=true)."


def replay_state_path(component_dir: str | os.PathLike) -> Path:
    return Path(component_dir) / STATE_FILE


def _refuse(path: Path, what: str) -> IntegrityError:
    return IntegrityError(f"replay buffer checkpoint {path}: {what}. {_FIX}")


def check_supported(buffer: ReplayBuffer) -> TensorStorage:
    """The buffer's storage, after checking the buffer is of the kind this adapter stores exactly.

    Raises:
        TypeError: another storage, writer or sampler kind, or prefetched batches pending (the message lists them).
    """
    storage = buffer.storage
    problems = []
    if not isinstance(storage, TensorStorage):
        problems.append(f"storage {type(storage).__name__} (expected a TensorStorage such as LazyTensorStorage)")
    elif storage.ndim != 1:
        problems.append(f"storage with ndim={storage.ndim} (expected 1)")
    if not isinstance(buffer.writer, RoundRobinWriter):
        problems.append(f"writer {type(buffer.writer).__name__} (expected a RoundRobinWriter)")
    elif buffer.writer.state_dict().keys() - {"_cursor", "_write_count"}:
        problems.append("a writer that tracks generations")
    if type(buffer.sampler) is not RandomSampler:
        problems.append(f"sampler {type(buffer.sampler).__name__} (expected RandomSampler)")
    if getattr(buffer, "_prefetch_queue", None):
        problems.append("prefetched batches pending")
    if problems:
        raise TypeError(
            f"ReplayBufferAdapter stores uniform round-robin tensor replays only; this buffer has {'; '.join(problems)}."
        )
    return storage


def _counters(buffer: ReplayBuffer) -> dict[str, Any]:
    state = buffer.state_dict()  # the storage's entry references the live tensors (nothing is copied)
    return {
        "batch_size": state["_batch_size"],
        "sample_calls": int(state["_sample_calls"]),
        "sampled_items": int(state["_sampled_items"]),
        "consume_after_n_samples": state["_consume_after_n_samples"],
    }


def _write_json(path: Path, value: Any) -> None:
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.")
    with os.fdopen(fd, "w") as f:
        json.dump(value, f, indent=1, sort_keys=True)
        f.write("\n")
    os.replace(tmp, path)


class _Holder:
    """A state-dict component over a plain dict (TorchRL's state-dict adapter writes and reads it)."""

    def __init__(self, state: Any = None) -> None:
        self.state = state

    def state_dict(self) -> Any:
        return self.state

    def load_state_dict(self, state: Any) -> None:
        self.state = state


def _int(value: Any, name: str, path: Path, low: int, high: int) -> int:
    if isinstance(value, bool) or not isinstance(value, int) or not low <= value <= high:
        raise _refuse(path, f"{name}={value!r}, expected an int in [{low}, {high}]")
    return value


class ReplayBufferAdapter(CheckpointAdapter):
    """Checkpoint adapter for TorchRL replay buffers over a :class:`~torchrl.data.TensorStorage` (module docstring).

    Reads its own format and, converting on load, TorchRL's ``dumps`` format of the previous checkpoints; while
    restoring such a checkpoint :meth:`reading_legacy` makes it answer to that format's adapter id.
    """

    adapter_id = REPLAY_ADAPTER
    format_version = _VERSION

    def reading_legacy(self, legacy: bool) -> None:
        """Answer to TorchRL's ``dump_load`` adapter id (a checkpoint of the previous format) or to this one's."""
        self.adapter_id = LEGACY_REPLAY_ADAPTER if legacy else REPLAY_ADAPTER
        self.format_version = DumpLoadCheckpointAdapter.format_version if legacy else _VERSION

    # -- save -----------------------------------------------------------------------------------------------------
    def save(self, component: ReplayBuffer, path: Path, *, args: tuple[Any, ...], kwargs: Mapping[str, Any]) -> None:
        if args or kwargs:
            raise TypeError("ReplayBufferAdapter takes no save options.")
        storage = check_supported(component)
        path = Path(path)
        path.mkdir(parents=True, exist_ok=True)
        n = len(storage)
        if n:
            rows = storage[slice(0, n)]
            rows.cpu().memmap(path / ROWS_DIR)
        transform_state = component.transform.state_dict()
        if transform_state:
            StateDictCheckpointAdapter().save(_Holder(transform_state), path / TRANSFORM_DIR, args=(), kwargs={})
        rng = component._rng
        if rng is not None:
            TensorDict({"state": rng.get_state()}).memmap(path / RNG_DIR)
        writer = component.writer.state_dict()
        _write_json(
            path / STATE_FILE,
            {
                "format": _FORMAT,
                "format_version": _VERSION,
                "capacity": int(storage.max_size),
                "len": n,
                "cursor": int(writer["_cursor"]),
                "write_count": int(writer["_write_count"]),
                "rng_device": None if rng is None else str(rng.device),
                "transform": bool(transform_state),
                **_counters(component),
            },
        )

    # -- load -----------------------------------------------------------------------------------------------------
    def load(
        self,
        component: ReplayBuffer,
        path: Path,
        *,
        map_location: Any = None,
        tensor_load_kwargs: Mapping[str, Any] | None = None,
        args: tuple[Any, ...] = (),
        kwargs: Mapping[str, Any] | None = None,
    ) -> None:
        del map_location, tensor_load_kwargs
        if args or kwargs:
            raise TypeError("ReplayBufferAdapter takes no load options.")
        path = Path(path)
        storage = check_supported(component)
        capacity = int(storage.max_size)
        if (path / STATE_FILE).is_file():
            state, rows, transform_state, rng = self._read(path, capacity)
        elif (path / "buffer_metadata.json").is_file():
            state, rows, transform_state, rng = self._read_legacy(path, capacity)
            logger.info("replay buffer %s: converted from TorchRL's dump format on load.", path)
        else:
            raise _refuse(path, f"neither {STATE_FILE} nor TorchRL's buffer_metadata.json is there")
        self._restore(component, storage, state, rows, transform_state, rng)

    @staticmethod
    def _check_counts(path: Path, capacity: int, saved_capacity: Any, n: Any, cursor: Any, writes: Any) -> None:
        if saved_capacity != capacity:
            raise _refuse(
                path,
                f"it was written for a buffer of capacity {saved_capacity!r}, this run's is {capacity} "
                "(buffer_size changed?); resume with the checkpoint's buffer_size",
            )
        n = _int(n, "len", path, 0, capacity)
        _int(cursor, "cursor", path, 0, capacity - 1 if capacity else 0)
        _int(writes, "write_count", path, n, 2**62)
        if n < capacity and cursor != n:
            raise _refuse(path, f"cursor {cursor} of a buffer that is not full must equal its length {n}")

    def _rows(self, path: Path, root: Path, n: int, *, declared: int) -> TensorDict | None:
        if n == 0:
            return None
        if not root.is_dir():
            raise _refuse(path, f"{n} rows declared but {root.name}/ is missing")
        td = open_memmap_safe(root, fix=_FIX)
        if td.batch_dims != 1 or td.shape[0] != declared:
            raise _refuse(path, f"{root.name}/ holds batch shape {list(td.shape)}, expected [{declared}]")
        return td[:n]

    def _read(self, path: Path, capacity: int):
        meta = read_json(path / STATE_FILE, what="replay buffer state", fix=_FIX)
        if not isinstance(meta, dict) or meta.get("format") != _FORMAT or meta.get("format_version") != _VERSION:
            raise _refuse(path, f"{STATE_FILE} is not format {_FORMAT!r} version {_VERSION}")
        self._check_counts(
            path, capacity, meta.get("capacity"), meta.get("len"), meta.get("cursor"), meta.get("write_count")
        )
        n = meta["len"]
        rows = self._rows(path, path / ROWS_DIR, n, declared=n)
        transform_state = None
        if meta.get("transform"):
            holder = _Holder()
            StateDictCheckpointAdapter().load(
                holder, path / TRANSFORM_DIR, map_location="cpu", tensor_load_kwargs={}, args=(), kwargs={}
            )
            transform_state = holder.state
        rng = None
        if meta.get("rng_device") is not None:
            rng = (open_memmap_safe(path / RNG_DIR, fix=_FIX)["state"].clone(), str(meta["rng_device"]))
        return meta, rows, transform_state, rng

    def _read_legacy(self, path: Path, capacity: int):
        buffer_meta = read_json(path / "buffer_metadata.json", what="replay buffer metadata", fix=_FIX)
        storage_meta = read_json(path / "storage" / "storage_metadata.json", what="storage metadata", fix=_FIX)
        writer_meta = read_json(path / "writer" / "metadata.json", what="writer metadata", fix=_FIX)
        if not all(isinstance(m, dict) for m in (buffer_meta, storage_meta, writer_meta)):
            raise _refuse(path, "a metadata file is not a JSON object")
        if storage_meta.get("is_pytree") or "generation_shape" in writer_meta:
            raise _refuse(path, "pytree storages and generation-tracking writers are not read")
        prefetch = path / "prefetch.pkl"
        if prefetch.exists():
            if not is_plain_data_pickle(prefetch):
                raise _refuse(path, "refusing pickled content ['prefetch.pkl'] (it imports or calls objects)")
            state = _PlainUnpickler(prefetch).load()
            declared = state if not isinstance(state, dict) else {k: state.get(k) for k in ("capacity", "queue")}
            if declared not in ({"capacity": 0, "queue": ()}, {"capacity": 0, "queue": []}):
                raise _refuse(
                    path,
                    f"prefetch.pkl declares {declared!r:.200}; the buffers checkpointed here prefetch nothing "
                    "(expected capacity 0 and an empty queue)",
                )
        if (path / "rng_state").exists():
            raise _refuse(path, "a buffer generator state (rng_state/) is not read in this format")
        n = storage_meta.get("len")
        cursor, writes = writer_meta.get("cursor"), writer_meta.get("write_count", n)
        shape = read_json(path / "storage" / "meta.json", what="storage metadata", fix=_FIX).get("shape")
        saved_capacity = shape[0] if isinstance(shape, list) and len(shape) == 1 else shape
        self._check_counts(path, capacity, saved_capacity, n, cursor, writes)
        rows = self._rows(path, path / "storage", n, declared=capacity)
        transform_state = None
        if (path / "transform.t").exists():
            transform_state = torch.load(path / "transform.t", map_location="cpu", weights_only=True)
        state = {
            "len": n,
            "cursor": cursor,
            "write_count": writes,
            "batch_size": buffer_meta.get("batch_size"),
            "sample_calls": buffer_meta.get("sample_calls", 0),
            "sampled_items": buffer_meta.get("sampled_items", 0),
            "consume_after_n_samples": buffer_meta.get("consume_after_n_samples"),
        }
        return state, rows, transform_state, None

    @staticmethod
    def _restore(
        buffer: ReplayBuffer,
        storage: TensorStorage,
        state: Mapping[str, Any],
        rows: TensorDict | None,
        transform_state: Any,
        rng: tuple[torch.Tensor, str] | None,
    ) -> None:
        path = "replay buffer"
        batch_size = state.get("batch_size")
        if batch_size is not None:
            _int(batch_size, "batch_size", Path(path), 1, 2**31)
        for name in ("sample_calls", "sampled_items"):
            _int(state.get(name, 0), name, Path(path), 0, 2**62)
        buffer.empty()
        if rows is not None:
            device = getattr(storage, "device", None)
            data = rows.clone()  # off the checkpoint's files (opened read-only) before the storage copies it in
            if device not in (None, "auto"):
                data = data.to(device)
            storage.set(torch.arange(rows.shape[0]), data)
        full = buffer.state_dict()
        full["_writer"] = {"_cursor": state["cursor"], "_write_count": state["write_count"]}
        full["_batch_size"] = batch_size
        full["_sample_calls"] = state.get("sample_calls", 0)
        full["_sampled_items"] = state.get("sampled_items", 0)
        full["_consume_after_n_samples"] = state.get("consume_after_n_samples")
        if transform_state is not None:
            full["_transforms"] = transform_state
        if rng is not None:
            full["_rng"] = rng
        buffer.load_state_dict(full)


class _PlainUnpickler(pickle.Unpickler):
    """Unpickles a file already checked opcode by opcode to hold plain data only; any import is refused anyway."""

    def __init__(self, path: Path) -> None:
        self._file = open(path, "rb")  # noqa: SIM115 - closed in load
        super().__init__(self._file)

    def find_class(self, module: str, name: str) -> Any:
        raise pickle.UnpicklingError(f"refusing to import {module}.{name}")

    def load(self) -> Any:
        try:
            return super().load()
        finally:
            self._file.close()
