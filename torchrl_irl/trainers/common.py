"""What every recipe shares: config with command-line overrides, run directory, TensorBoard, checkpoints.

Recipe conventions (README documents them once):

* overrides ``key=value`` on the command line (OmegaConf dot-list syntax, as in TorchRL's sota
  implementations): ``env=``, ``seed=``, ``num_demos=``, ``total_frames=``, ``log_dir=``, ``checkpoint_dir=``,
  ``resume=``, ``overwrite=``, ``resume_override=``; each is type- and range-checked
  (:mod:`torchrl_irl.config_schema`); an unknown key is an error naming the key and the known ones;
* TensorBoard events under ``<log_dir>/<run_name>/``;
* checkpoints (atomic, rotated, via :mod:`torchrl.checkpoint`, hashed and pickle-free via
  :mod:`torchrl_irl.trainers.rundir`) under ``checkpoint_dir`` (default: the run directory's ``checkpoints/``);
  ``resume=true`` continues from the newest intact one, with the same result-changing settings;
* one run per run directory (a lock), SIGTERM/SIGINT stop at the next checkpoint (:class:`RunContext`);
* ``summary.json`` in the run directory.
"""

from __future__ import annotations

import dataclasses
import json
import logging
import os
import random
import shlex
import shutil
import signal
import sys
import tempfile
import threading
import time
import weakref
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import torch
from omegaconf import DictConfig, OmegaConf
from torchrl.checkpoint import Checkpoint, GlobalRNGState, RunCheckpointer

from torchrl_irl.cli import fail
from torchrl_irl.config import flat_config
from torchrl_irl.config_schema import ConfigError, ConfigSchema
from torchrl_irl.trainers.rundir import (
    LOCK_FILE,
    GracefulStop,
    RunDirError,
    RunDirLock,
    VerifiedAdapter,
    clean_checkpoint_leftovers,
    config_differences,
    intact_checkpoints,
    saved_config,
)

logger = logging.getLogger(__name__)

__all__ = [
    "GeneratorState",
    "GracefulStop",
    "RunContext",
    "RunDirError",
    "load_config",
    "release_runs",
    "run_cli",
    "seed_everything",
    "write_summary",
]


class PortableRNGState(GlobalRNGState):
    """TorchRL's :class:`~torchrl.checkpoint.GlobalRNGState` that a CPU machine can restore from a GPU run.

    A checkpoint written by a run on ``device=cuda`` holds the CUDA generators' state as well; TorchRL refuses to
    load it where CUDA is unavailable. Here the Python, NumPy and torch CPU streams are restored and the CUDA one is
    dropped with a warning: what ran on the GPU's generator (the policy's action samples on a GPU learner) draws
    from the CPU's on resume, so a resume across devices continues the run but is not bitwise.
    """

    def load_state_dict(self, state_dict: dict[str, Any]) -> None:
        if "torch_cuda" in state_dict and not torch.cuda.is_available():
            logger.warning("resume: the checkpoint's CUDA generator state is not restored (no CUDA here).")
            state_dict = {k: v for k, v in state_dict.items() if k != "torch_cuda"}
        super().load_state_dict(state_dict)


class GeneratorState:
    """Checkpoint adapter for a local :class:`torch.Generator` (minibatch sampling, splits)."""

    def __init__(self, generator: torch.Generator) -> None:
        self.generator = generator

    def state_dict(self) -> dict[str, torch.Tensor]:
        return {"state": self.generator.get_state()}

    def load_state_dict(self, state: dict[str, torch.Tensor]) -> None:
        self.generator.set_state(state["state"])


def load_config(default_path: str | os.PathLike, argv: Sequence[str] | None = None) -> DictConfig:
    """Load a recipe's YAML config and merge ``key=value`` overrides, each checked against the recipe's schema.

    Types and ranges come from :class:`~torchrl_irl.config_schema.ConfigSchema` (derived from ``config.yaml``).

    Raises:
        ConfigError: (a ``ValueError``) for an override that is not ``key=value``, names a key the config does
            not have, or has the wrong type or an out-of-range value; the message names key, value and fix.
    """
    schema = ConfigSchema.from_yaml(default_path)
    overrides = schema.parse_overrides([a for a in (argv or []) if a != "--debug"])
    cfg = OmegaConf.load(default_path)
    for name, value in overrides.items():
        cfg[name] = value
    schema.check(cfg)
    OmegaConf.set_struct(cfg, True)
    return cfg


def seed_everything(seed: int) -> None:
    random.seed(seed)
    np.random.seed(seed)  # noqa: NPY002 - third-party code draws from the legacy global generator
    torch.manual_seed(seed)


def _atomic_write_text(path: Path, text: str) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.")
    with os.fdopen(fd, "w") as f:
        f.write(text)
    os.replace(tmp, path)


_EXTRAS: dict[Path, dict[str, Any]] = {}  # run directory -> fields RunContext adds to summary.json
_ACTIVE: list[weakref.ref] = []


def write_summary(run_dir: str | os.PathLike, summary: dict[str, Any]) -> Path:
    """Write ``summary.json`` atomically and return its path (with the run's resume record, if any)."""
    path = Path(run_dir) / "summary.json"
    summary = {**summary, **_EXTRAS.get(Path(run_dir).resolve(), {})}
    _atomic_write_text(path, json.dumps(summary, indent=2, sort_keys=True, default=float) + "\n")
    return path


def release_runs(*, failed: bool = False) -> None:
    """Release the lock of every live :class:`RunContext` of this process (the CLI and tests call it).

    With ``failed=True`` a run directory created by this process that holds no checkpoint is removed too
    (a run that stopped on a user error leaves nothing behind).
    """
    for ref in reversed(_ACTIVE):  # newest first: each puts back the signal handlers it found
        run = ref()
        if run is not None:
            run.release(failed=failed)
    _ACTIVE.clear()


def _plain(cfg: DictConfig) -> dict[str, Any]:
    return OmegaConf.to_container(cfg, resolve=True)


class RunContext:
    """Run directory, TensorBoard logger and checkpointer for one recipe run.

    * The run directory is locked (``fcntl.flock``) for the lifetime of the run: a second run into it fails at
      once naming the holder's PID.
    * ``resume=false`` into a directory that holds a run refuses, unless ``overwrite=true``, which moves the old
      directory aside to ``<run_dir>.old-<time>`` (never deletes it).
    * Leftovers of an interrupted checkpoint write are cleaned before anything is read.
    * ``resume=true`` picks the newest *intact* checkpoint (sizes + SHA-256 of each component, pickle refused);
      a corrupted one is logged and moved aside. The merged config stored in it must match this run's on every
      key that changes the result (budgets may grow; ``resume_override=[key,...]`` allows a deliberate change,
      recorded in ``summary.json``), else :class:`~torchrl_irl.config_schema.ConfigError` lists the keys.
    * SIGTERM / SIGINT ask for a stop: the next scheduled checkpoint is written and
      :class:`~torchrl_irl.trainers.rundir.GracefulStop` (exit code 0) says how to resume.

    Args:
        cfg: the recipe's typed config (:mod:`torchrl_irl.config`; stored flat, by command-line name, in every
            manifest) or a flat OmegaConf config; reads ``log_dir``, ``run_name`` (optional), ``checkpoint_dir``, ``resume``,
            ``overwrite`` and ``resume_override`` (optional), ``checkpoint_interval``.
        algo: algorithm name, used in the default run name.
    """

    def __init__(self, cfg: Any, algo: str) -> None:
        if dataclasses.is_dataclass(cfg):  # a typed recipe config: its flat view (command-line names) is stored
            cfg = OmegaConf.create(flat_config(cfg))
        self.cfg = cfg
        run_name = cfg.get("run_name") or f"{algo}_{cfg.env.replace('/', '_')}_seed{cfg.seed}"
        self.run_dir = Path(cfg.log_dir) / run_name
        self._created = not self.run_dir.exists()
        self._locks: list[RunDirLock] = []
        self._resume_path: Path | None = None
        self._checkpointer = None
        self._saved = False
        self._stop_signal: int | None = None
        self._old_handlers: dict[int, Any] = {}
        self.logger = None
        self.checkpoint_dir = Path(cfg.get("checkpoint_dir") or (self.run_dir / "checkpoints"))
        try:
            self._prepare(cfg)
        except BaseException:
            self.release(failed=True)
            raise
        from torchrl.record.loggers.tensorboard import TensorboardLogger

        self.logger = TensorboardLogger(exp_name=run_name, log_dir=str(Path(cfg.log_dir)))
        _atomic_write_text(self.run_dir / "config.yaml", OmegaConf.to_yaml(cfg))
        self._install_signal_handlers()
        _ACTIVE.append(weakref.ref(self))
        self.start_time = time.perf_counter()

    # -- run directory -------------------------------------------------------------------------------------------
    def _lock(self) -> None:
        self._locks.append(RunDirLock(self.run_dir))
        inside = self.checkpoint_dir.resolve().is_relative_to(self.run_dir.resolve())
        if not inside:
            self._locks.append(RunDirLock(self.checkpoint_dir))

    def _holds_a_run(self) -> list[str]:
        """What marks a run here: its ``summary.json`` or any checkpoint (a start that failed before both is not)."""
        found = ["summary.json"] if (self.run_dir / "summary.json").exists() else []
        if self.checkpoint_dir.exists():
            found += [
                f"{self.checkpoint_dir.name}/{p.name}" for p in self.checkpoint_dir.iterdir() if p.name != LOCK_FILE
            ]
        return sorted(found)

    def _prepare(self, cfg: DictConfig) -> None:
        self._lock()
        resume = bool(cfg.get("resume"))
        if not resume:
            found = self._holds_a_run()
            if found and not cfg.get("overwrite", False):
                raise RunDirError(
                    f"run directory {self.run_dir} already holds a run ({', '.join(found[:5])}). "
                    "Continue it with resume=true, pick another run_name=/log_dir=, or pass overwrite=true to move "
                    "it aside (nothing is deleted)."
                )
            if found:
                self._move_aside()
        clean_checkpoint_leftovers(self.checkpoint_dir)
        if resume:
            self._choose_checkpoint(cfg)

    def _move_aside(self) -> None:
        stamp = time.strftime("%Y%m%d-%H%M%S")
        for lock in self._locks:
            lock.release()
        self._locks.clear()
        moved = []
        for folder in dict.fromkeys([self.run_dir, self.checkpoint_dir]):
            if folder.exists() and (
                folder == self.run_dir or not folder.resolve().is_relative_to(self.run_dir.resolve())
            ):
                aside = folder.with_name(f"{folder.name}.old-{stamp}-{os.getpid()}")
                os.replace(folder, aside)
                moved.append(str(aside))
        logger.warning("overwrite=true: moved the previous run aside to %s", ", ".join(moved))
        self._created = True
        self._lock()

    def _choose_checkpoint(self, cfg: DictConfig) -> None:
        candidates = intact_checkpoints(self.checkpoint_dir)
        if not candidates:
            logger.warning("resume=true but no intact checkpoint in %s: starting from scratch.", self.checkpoint_dir)
            return
        self._resume_path = candidates[0]
        saved = saved_config(self._resume_path)
        if saved is None:
            logger.warning("checkpoint %s stores no config; its settings cannot be compared.", self._resume_path)
            return
        allowed = list(cfg.get("resume_override") or [])
        now = _plain(cfg)
        unknown = sorted(set(allowed) - set(now))
        if unknown:
            raise ConfigError(f"resume_override={allowed}: {unknown} are not config keys.")
        refused, changes = config_differences(saved, now, allowed=allowed)
        if refused:
            listing = "; ".join(f"{k}: checkpoint {a!r}, now {b!r}" for k, (a, b) in refused.items())
            raise ConfigError(
                f"resume=true: the checkpoint {self._resume_path} was made with other settings that change the "
                f"result ({listing}). Resume with the checkpoint's values, or allow the change deliberately with "
                f"resume_override=[{','.join(refused)}] (recorded in summary.json), or start a new run "
                "(run_name=... or overwrite=true)."
            )
        if changes:
            logger.warning("resume_override: continuing with changed %s", changes)
            _EXTRAS[self.run_dir.resolve()] = {
                "resume_overrides": {k: {"checkpoint": a, "now": b} for k, (a, b) in changes.items()},
                "resumed_from": str(self._resume_path),
            }

    def release(self, *, failed: bool = False) -> None:
        """Unlock the run directory; with ``failed`` remove it if this run created it and saved nothing."""
        self._restore_signal_handlers()
        for lock in self._locks:
            lock.release()
        self._locks.clear()
        if failed and self._created and not self._saved and self.run_dir.exists():
            if not (self.checkpoint_dir.exists() and any(self.checkpoint_dir.iterdir())):
                if self.logger is not None:
                    self.logger.experiment.close()
                shutil.rmtree(self.run_dir, ignore_errors=True)
                self._created = False

    # -- signals --------------------------------------------------------------------------------------------------
    def _install_signal_handlers(self) -> None:
        if threading.current_thread() is not threading.main_thread():
            return
        for sig in (signal.SIGTERM, signal.SIGINT):
            self._old_handlers[sig] = signal.signal(sig, self._on_signal)

    def _restore_signal_handlers(self) -> None:
        for sig, handler in self._old_handlers.items():
            if signal.getsignal(sig) == self._on_signal:  # not when a later run installed its own since
                signal.signal(sig, handler)
        self._old_handlers.clear()

    def _on_signal(self, signum: int, frame: Any) -> None:
        if self._stop_signal is not None and signum == signal.SIGINT:
            raise KeyboardInterrupt  # a second Ctrl-C stops at once
        self._stop_signal = signum
        logger.warning("%s received: stopping at the next checkpoint.", signal.Signals(signum).name)

    @property
    def stop_requested(self) -> bool:
        return self._stop_signal is not None

    def graceful_stop(self, step: int, path: Path | None) -> GracefulStop:
        argv = [a for a in sys.argv if not a.startswith(("resume=", "overwrite="))]
        command = " ".join(["python", *(shlex.quote(a) for a in argv), "resume=true"])
        name = signal.Signals(self._stop_signal).name if self._stop_signal else "stop"
        message = f"stopped on {name} at step {step}; checkpoint {path}. Resume with: {command}"
        logger.warning("%s", message)
        self.close()
        return GracefulStop(message)

    # -- logging and checkpoints ---------------------------------------------------------------------------------
    def log(self, metrics: dict[str, float], step: int) -> None:
        for name, value in metrics.items():
            if value is None:
                continue
            self.logger.log_scalar(name, float(value), step=step)

    def checkpointer(self, interval: int, **components: Any):
        """A :class:`torchrl.checkpoint.RunCheckpointer` over ``components`` (+ global RNG state).

        The merged config is stored in each checkpoint's manifest metadata (``config``), next to ``step``.

        With ``resume=true`` and an intact checkpoint, the components are restored in place. Every component is
        saved through :class:`~torchrl_irl.trainers.rundir.VerifiedAdapter` (sizes + SHA-256, pickle refused).
        """
        checkpoint = Checkpoint()
        for name, value in {"rng": PortableRNGState(), **components}.items():
            checkpoint.register(name, value, adapter=VerifiedAdapter.for_component(value))
        run = _StoppableCheckpointer(
            self,
            checkpoint,
            directory=self.checkpoint_dir,
            interval=interval,
            keep_last=2,
            resume_path=self._resume_path,
        )
        # device-agnostic: every tensor is read onto the CPU, then copied into the modules and optimisers wherever
        # they live (a GPU run resumes on a CPU and vice versa); generators' states must be CPU tensors anyway
        run.restore(map_location="cpu")
        self._checkpointer = run
        return run

    def elapsed(self) -> float:
        return time.perf_counter() - self.start_time

    def close(self) -> None:
        if self.logger is not None:
            self.logger.experiment.flush()
            self.logger.experiment.close()
        self.release()


class _StoppableCheckpointer(RunCheckpointer):
    """TorchRL's RunCheckpointer that stores the config and turns a pending SIGTERM/SIGINT into a checkpoint +
    :class:`GracefulStop`."""

    def __init__(self, run: RunContext, *args: Any, **kwargs: Any) -> None:
        super().__init__(*args, **kwargs)
        self._run = run
        self._config = _plain(run.cfg)

    def _save(self, step: int, *, force: bool) -> Path | None:
        # RunCheckpointer.save, with the merged config in the manifest metadata, on a fixed schedule: the first step
        # at or past each multiple of the interval, so an off-schedule save (a graceful stop's) moves no later one
        due = step // self.interval > self._last_step // self.interval
        if self.rotation is None or (step == self._last_step if force else not due):
            return None
        path = self.rotation.save(
            self.checkpoint,
            step=step,
            components=set(self.checkpoint.components) - self.exclude,
            metadata={"step": step, "config": self._config},
        )
        self._last_step = step
        self._run._saved = True
        logger.info("Saved checkpoint to %s", path)
        return path

    def save(self, step: int, *, force: bool = False) -> Path | None:
        path = self._save(step, force=force)
        if self._run.stop_requested and not force:
            path = self._save(step, force=True) or path or self.rotation.latest()
            raise self._run.graceful_stop(step, path)
        return path


def run_cli(main: Callable[[list[str]], Any], argv: Sequence[str] | None = None) -> None:
    """Run a recipe's ``main`` as a command: user errors print one line and exit 2 (``--debug``: traceback).

    A graceful stop (SIGTERM/SIGINT) exits 0 after its checkpoint; the line saying how to resume is logged.
    A run directory created by a run that failed before its first checkpoint is removed.
    """
    argv = list(sys.argv[1:] if argv is None else argv)
    debug = "--debug" in argv
    argv = [a for a in argv if a != "--debug"]
    logging.basicConfig(level=logging.INFO, format="%(asctime)s %(name)s %(levelname)s %(message)s")
    try:
        main(argv)
    except GracefulStop:
        release_runs()
        raise
    except (ValueError, FileNotFoundError, RunDirError) as err:
        release_runs(failed=True)
        fail(err, debug=debug)
