"""Run-directory safety and trustworthy checkpoints, shared by every recipe through :class:`RunContext`.

* :class:`RunDirLock`: one ``fcntl.flock`` per run directory (released by the kernel when the process dies);
  a second run into the same directory fails at once, naming the holder's PID.
* :func:`clean_checkpoint_leftovers`: ``.stage-*`` / ``.delete-*`` / ``.archive-*`` temporaries of an
  interrupted :mod:`torchrl.checkpoint` write are removed (under the lock, so no writer is alive), and a
  ``.backup-*`` whose checkpoint is gone is put back.
* :class:`VerifiedAdapter`: wraps TorchRL's checkpoint adapters; each component directory gets an
  ``integrity.json`` (sizes + SHA-256) at save, checked at load, and TensorDict payloads are opened with pickle
  refused. :func:`intact_checkpoints` walks the rotation newest first and skips (and moves aside) a corrupted
  checkpoint, logging it, so a resume falls back to the previous intact one.
* :func:`config_differences`: the keys that would change the result of a resumed run.
* :class:`GracefulStop`: raised (exit code 0) at the next checkpoint after SIGTERM/SIGINT.
"""

from __future__ import annotations

import fcntl
import logging
import os
import shutil
import time
from collections.abc import Iterable, Mapping
from pathlib import Path
from typing import Any

import torch
from torchrl.checkpoint import (
    Checkpoint,
    CheckpointAdapter,
    CheckpointError,
    DumpLoadCheckpointAdapter,
    JSONCheckpointAdapter,
    StateDictCheckpointAdapter,
)
from torchrl.data import ReplayBuffer

from torchrl_irl.integrity import (
    IntegrityError,
    is_plain_data_pickle,
    open_memmap_safe,
    verify_manifest,
    write_manifest,
)
from torchrl_irl.trainers.replay_checkpoint import ReplayBufferAdapter, check_supported

logger = logging.getLogger(__name__)

__all__ = [
    "FREE_KEYS",
    "GROWABLE_KEYS",
    "GracefulStop",
    "CHECKPOINT_FORMAT",
    "RUN_MARKER",
    "RunDirError",
    "RunDirLock",
    "check_run_name",
    "VerifiedAdapter",
    "clean_checkpoint_leftovers",
    "config_differences",
    "reproducing_command",
    "intact_checkpoints",
    "move_aside_corrupted",
    "verify_checkpoint",
]

LOCK_FILE = ".lock"
#: written into every run directory (and a checkpoint_dir outside it) when a run creates it; overwrite=true moves
#: only a directory that holds it
RUN_MARKER = ".torchrl_irl-run"
#: the checkpoint layout written now (manifest metadata ``format_version``); checkpoints without it are format 1
#: (replay buffers as TorchRL's dump, converted on load)
CHECKPOINT_FORMAT = 2
PREFIX = "checkpoint-"
# keys that never change what a run computes (where it writes, what it prints, whether it exports at the end)
FREE_KEYS = frozenset(
    {
        "log_dir",
        "run_name",
        "checkpoint_dir",
        "resume",
        "overwrite",
        "resume_override",
        "progress",
        "device",
        "sac_fast_path",  # the same SAC objective and update on plain tensors (float rounding only; tested)
        "export",
        "export_dir",
    }
)
#: keys that say where a run writes, what it prints and how it was resumed: left out of a command that reproduces it
#: (so a recorded command carries no machine's paths)
WHERE_KEYS = (
    "log_dir",
    "run_name",
    "checkpoint_dir",
    "export_dir",
    "resume",
    "overwrite",
    "resume_override",
    "progress",
)


def reproducing_command(command: str) -> str:
    """``command`` without its :data:`WHERE_KEYS` overrides: what reproduces the run on any machine.

    Examples:
        >>> reproducing_command("python recipes/expert/train.py env=Ant-v5 log_dir=/root/runs resume=true seed=1")
        'python recipes/expert/train.py env=Ant-v5 seed=1'
    """
    return " ".join(a for a in command.split() if a.partition("=")[0] not in WHERE_KEYS)


# budgets: a resumed run may go further (never back)
GROWABLE_KEYS = frozenset(
    {
        "total_frames",
        "num_steps",
        "num_iterations",
        "iterations",
        "num_rounds",
        "eval_interval",
        "checkpoint_interval",
        "val_interval",
        "final_eval_episodes",
    }
)


class RunDirError(RuntimeError):
    """The run directory cannot be used as asked (locked by another run, holds another run, leftovers)."""


def check_run_name(name: Any) -> str:
    """``name`` if it is one safe path component, else :class:`RunDirError` with the reason.

    Refused: empty, ``.``/``..``, a path separator, a leading ``~`` or ``-``, control characters, more than 200
    characters. A run directory is always ``<log_dir>/<run_name>``, so every path a run writes stays in ``log_dir``.
    """
    text = str(name)
    reason = None
    if not isinstance(name, str) or not text.strip():
        reason = "it is empty" if not text.strip() else f"it is a {type(name).__name__}, not a string"
    elif text in (".", ".."):
        reason = f"{text!r} is not a directory name"
    elif "/" in text or "\\" in text or (os.altsep and os.altsep in text):
        reason = "it holds a path separator (an absolute path or a path into another directory)"
    elif text.startswith("~"):
        reason = "it starts with '~' (a home directory)"
    elif text.startswith("-"):
        reason = "it starts with '-'"
    elif any(ord(c) < 32 or ord(c) == 127 for c in text):
        reason = "it holds control characters"
    elif len(text) > 200:
        reason = f"it is {len(text)} characters long (at most 200)"
    if reason is not None:
        raise RunDirError(
            f"run_name={text!r}: must be a single directory name inside log_dir, but {reason}. "
            "Pick a plain name (letters, digits, '-', '_', '.'), e.g. run_name=my_run; put the parent directory in "
            "log_dir=."
        )
    return text


class GracefulStop(SystemExit):
    """Raised at the first checkpoint after SIGTERM/SIGINT, once that checkpoint is written (exit code 0)."""

    def __init__(self, message: str) -> None:
        super().__init__(0)
        self.message = message

    def __str__(self) -> str:
        return self.message


class RunDirLock:
    """An exclusive ``flock`` on ``<directory>/.lock`` holding the owner's PID.

    The lock guards against other *processes*. Within one process a new lock on a directory this process
    already holds takes the lock over (recipes run one after another in-process, e.g. in tests, and a run that
    raised may not have released its lock yet); the flock itself is never dropped in between.

    Raises:
        RunDirError: another live process holds the lock (its PID is in the message).
    """

    _held: dict[str, RunDirLock] = {}

    def __init__(self, directory: Path) -> None:
        self._fd: int | None = None
        self.path = Path(directory) / LOCK_FILE
        self.path.parent.mkdir(parents=True, exist_ok=True)
        key = str(self.path.resolve())
        previous = RunDirLock._held.get(key)
        if previous is not None and previous.held:
            self._fd, previous._fd = previous._fd, None
            RunDirLock._held[key] = self
            logger.debug("run directory lock %s taken over from an earlier run of this process", self.path)
            return
        fd = os.open(self.path, os.O_RDWR | os.O_CREAT, 0o644)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            holder = os.read(fd, 64).decode(errors="replace").strip() or "unknown"
            os.close(fd)
            raise RunDirError(
                f"run directory {self.path.parent} is in use by another run (PID {holder}, lock {self.path}). "
                "Wait for it to finish, stop it, or use another run_name=/log_dir=."
            ) from None
        os.ftruncate(fd, 0)
        os.write(fd, f"{os.getpid()}\n".encode())
        os.fsync(fd)
        self._fd = fd
        RunDirLock._held[key] = self

    def release(self) -> None:
        if self._fd is not None:
            fcntl.flock(self._fd, fcntl.LOCK_UN)
            os.close(self._fd)
            self._fd = None
            if RunDirLock._held.get(str(self.path.resolve())) is self:
                del RunDirLock._held[str(self.path.resolve())]

    @property
    def held(self) -> bool:
        return self._fd is not None

    def __del__(self) -> None:
        self.release()


def clean_checkpoint_leftovers(directory: Path) -> list[str]:
    """Remove the temporaries of interrupted checkpoint writes and prunes; restore an orphaned backup.

    Call it only while holding the run directory's lock (no writer can be alive). Returns what was done.
    """
    done: list[str] = []
    directory = Path(directory)
    if not directory.is_dir():
        return done
    for path in sorted(directory.iterdir()):
        name = path.name
        if not name.startswith("."):
            continue
        if ".backup-" in name:
            original = directory / name[1:].split(".backup-")[0]
            if not original.exists():
                os.replace(path, original)  # killed between the two renames of a publish: the backup is the copy
                done.append(f"restored {original.name} from {name}")
                continue
        if any(tag in name for tag in (".stage-", ".delete-", ".archive-", ".backup-")):
            if path.is_dir() and not path.is_symlink():
                shutil.rmtree(path)
            else:
                path.unlink(missing_ok=True)
            done.append(f"removed {name}")
    if done:
        logger.warning("checkpoints %s: cleaned leftovers of an interrupted write: %s", directory, "; ".join(done))
    return done


class VerifiedAdapter(CheckpointAdapter):
    """A TorchRL checkpoint adapter that hashes its component's files at save and checks them before loading.

    It keeps the wrapped adapter's ``adapter_id`` and ``format_version`` (the manifest stays TorchRL's).
    Loading refuses a component directory whose ``integrity.json`` does not match, that holds pickle files,
    or whose TensorDict payload holds a pickled leaf.
    """

    def __init__(self, inner: CheckpointAdapter) -> None:
        self.inner = inner

    @property
    def adapter_id(self) -> str:
        return self.inner.adapter_id

    @property
    def format_version(self) -> int:
        return self.inner.format_version

    @classmethod
    def for_component(cls, value: Any) -> VerifiedAdapter:
        """Wrap the adapter :class:`torchrl.checkpoint.Checkpoint` would infer for ``value``; a replay buffer gets
        :class:`~torchrl_irl.trainers.replay_checkpoint.ReplayBufferAdapter` (filled rows only, nothing pickled)."""
        if isinstance(value, ReplayBuffer):
            check_supported(value)  # at registration, not at the first checkpoint
            return cls(ReplayBufferAdapter())
        if callable(getattr(value, "dump", None)) and callable(getattr(value, "load", None)):
            return cls(DumpLoadCheckpointAdapter())
        if callable(getattr(value, "state_dict", None)) and callable(getattr(value, "load_state_dict", None)):
            return cls(StateDictCheckpointAdapter())
        return cls(JSONCheckpointAdapter())

    def save(self, component: Any, path: Path, *, args: tuple[Any, ...], kwargs: Mapping[str, Any]) -> Any:
        out = self.inner.save(component, path, args=args, kwargs=kwargs)
        Path(path).mkdir(parents=True, exist_ok=True)
        write_manifest(path)
        return out

    def load(self, component: Any, path: Path, **kwargs: Any) -> Any:
        verify_component(path)
        return self.inner.load(component, path, **kwargs)

    def _detach_from_load_path(self, component: Any) -> None:
        self.inner._detach_from_load_path(component)


_FIX = "The checkpoint is not used; resume falls back to an older intact one, or start afresh (overwrite=true)."


_READ_AS_DATA = (".memmap", ".json")  # raw tensor bytes and JSON: never unpickled


def _screen_other_files(path: Path) -> None:
    """Every file of a component is raw tensor bytes, JSON or a plain-data pickle; the one exception is the
    ``transform.t`` of a replay buffer in TorchRL's dump format (previous checkpoints), which must load with
    ``weights_only=True`` (plain tensors) here and is read that way by the replay adapter."""
    for f in sorted(path.rglob("*")):
        if not f.is_file() or f.suffix in _READ_AS_DATA or f.suffix in (".pickle", ".pkl"):
            continue
        rel = f.relative_to(path).as_posix()
        if rel == "transform.t" and (path / "buffer_metadata.json").is_file():
            try:
                torch.load(f, map_location="cpu", weights_only=True)
            except Exception as err:  # noqa: BLE001 - any failure of the safe loader is a refusal
                raise IntegrityError(
                    f"checkpoint component {path}: refusing {rel} (not plain tensors: {type(err).__name__}). {_FIX}"
                ) from None
            continue
        raise IntegrityError(
            f"checkpoint component {path}: refusing {rel} (this library writes only .memmap and .json files in a "
            f"checkpoint; anything else could be a pickle). {_FIX}"
        )


def verify_component(path: Path) -> None:
    """Sizes and hashes of one component directory; any pickle in it must be plain data
    (:func:`~torchrl_irl.integrity.is_plain_data_pickle`: TorchRL's replay buffer dump of the previous checkpoints
    holds one), any other file raw tensor bytes or JSON; TensorDict payloads without pickles are test-opened
    read-only with pickle refused."""
    path = Path(path)
    pickles = sorted(p for p in path.rglob("*") if p.suffix in (".pickle", ".pkl"))
    unsafe = [p.relative_to(path).as_posix() for p in pickles if not is_plain_data_pickle(p)]
    if unsafe:
        raise IntegrityError(
            f"checkpoint component {path}: refusing pickled content {unsafe} (it imports or calls objects: "
            f"unpickling it could run code). {_FIX}"
        )
    verify_manifest(path, fix=_FIX)
    _screen_other_files(path)
    roots = {m.parent for m in path.rglob("meta.json") if not (m.parent.parent / "meta.json").exists()}
    for root in sorted(roots):
        if not any(p.is_relative_to(root) for p in pickles):
            open_memmap_safe(root, fix=_FIX)


def verify_checkpoint(path: Path) -> None:
    """Check every component of a checkpoint directory (manifest readable, each component intact).

    Raises:
        IntegrityError: the first problem found, naming the file.
    """
    path = Path(path)
    try:
        manifest = Checkpoint.manifest(path)
    except (CheckpointError, OSError, ValueError, TypeError) as err:
        raise IntegrityError(f"checkpoint {path}: unreadable manifest ({err}). {_FIX}") from err
    for name, record in manifest["components"].items():
        comp = path / record["path"]
        if not comp.is_dir():
            raise IntegrityError(f"checkpoint {path}: component {name!r} directory {comp} is missing. {_FIX}")
        verify_component(comp)


def intact_checkpoints(directory: Path, *, move_aside: bool = True) -> list[Path]:
    """The checkpoints of a rotation directory from the newest intact one (:func:`verify_checkpoint`) down.

    Walking from the newest, each corrupted checkpoint is logged; once an intact one is found the corrupted
    ones are (``move_aside``) renamed ``corrupt-<name>-<time>`` (never deleted, no longer picked by the
    rotation). Older checkpoints are returned unchecked behind it (each is verified again when loaded).

    Raises:
        IntegrityError: there are checkpoints but none is intact (nothing is moved; the message lists why).
    """
    directory = Path(directory)
    if not directory.is_dir():
        return []
    candidates = sorted(
        (p for p in directory.iterdir() if p.name.startswith(PREFIX) and p.name[len(PREFIX) :].isdigit()),
        key=lambda p: int(p.name[len(PREFIX) :]),
        reverse=True,
    )
    corrupted: list[tuple[Path, IntegrityError]] = []
    for i, path in enumerate(candidates):
        try:
            verify_checkpoint(path)
        except IntegrityError as err:
            logger.warning("checkpoint %s is corrupted, falling back to the previous one: %s", path.name, err)
            corrupted.append((path, err))
            continue
        if move_aside:
            for bad, _ in corrupted:
                move_aside_corrupted(bad)
        return candidates[i:]
    if corrupted:
        listing = "; ".join(f"{p.name}: {e}" for p, e in corrupted)
        raise IntegrityError(
            f"resume: no intact checkpoint in {directory} ({listing}). Restore one, or start afresh with "
            "resume=false overwrite=true (the run directory is moved aside, not deleted)."
        )
    return []


def move_aside_corrupted(path: Path) -> Path:
    """Rename a refused checkpoint ``corrupt-<name>-<time>`` (kept, no longer picked by the rotation)."""
    aside = path.with_name(f"corrupt-{path.name}-{time.strftime('%Y%m%d-%H%M%S')}")
    os.replace(path, aside)
    logger.warning("moved the refused checkpoint aside to %s", aside)
    return aside


def saved_config(checkpoint: Path) -> dict[str, Any] | None:
    """The merged config stored in a checkpoint's manifest metadata (``None`` for older checkpoints)."""
    value = Checkpoint.manifest(checkpoint).get("metadata", {}).get("config")
    return value if isinstance(value, dict) else None


def config_differences(
    saved: Mapping[str, Any], now: Mapping[str, Any], *, allowed: Iterable[str] = ()
) -> tuple[dict[str, tuple[Any, Any]], dict[str, tuple[Any, Any]]]:
    """``(refused, allowed_changes)``: keys whose values differ between a checkpoint's config and this run's.

    Free keys (paths, progress bars) never count; budget keys may grow; ``allowed`` keys (``resume_override``)
    may change and are reported in ``allowed_changes``.
    """
    allowed = set(allowed)
    refused: dict[str, tuple[Any, Any]] = {}
    changes: dict[str, tuple[Any, Any]] = {}
    for key in sorted(set(saved) | set(now)):
        if key in FREE_KEYS:
            continue
        a, b = saved.get(key, "<absent>"), now.get(key, "<absent>")
        if a == b:
            continue
        if key in allowed:
            changes[key] = (a, b)
        elif key in GROWABLE_KEYS and isinstance(a, (int, float)) and isinstance(b, (int, float)) and b >= a:
            continue
        else:
            refused[key] = (a, b)
    return refused, changes
