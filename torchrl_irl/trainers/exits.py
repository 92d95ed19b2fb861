"""How a recipe run ends when run as a command: one line and a stated exit code for every failure a user can act on.

:func:`run_cli` is what ``recipes/<algo>/train.py`` calls under ``if __name__ == "__main__"``. Exit codes: 0 done
(or a graceful SIGTERM/SIGINT stop after its checkpoint), 2 a user error, 3 a write failed (disk full, read-only),
4 a collector worker died; 3 and 4 name the last intact checkpoint and the command that resumes.
"""

from __future__ import annotations

import errno
import re
import sys
from collections.abc import Callable, Sequence
from typing import Any

from torchrl_irl.cli import configure_logging, fail
from torchrl_irl.trainers.common import (
    EXIT_WORKER,
    EXIT_WRITE,
    CheckpointWriteError,
    last_checkpoint,
    os_error_reason,
    release_runs,
    resume_command,
)
from torchrl_irl.trainers.rundir import GracefulStop, RunDirError

__all__ = ["run_cli"]

_WRITE_ERRNOS = frozenset({errno.ENOSPC, errno.EDQUOT, errno.EROFS, errno.EACCES, errno.EPERM, errno.EFBIG})
_WORKER_DIED = "At least one process failed"  # TorchRL's message when a collector worker process is gone


def _write_error(err: BaseException) -> OSError | None:
    """The ``OSError`` behind ``err`` when it is the machine refusing a write (disk full, read-only, no access)."""
    while err is not None:
        if isinstance(err, CheckpointWriteError):
            return err.err
        if isinstance(err, OSError) and err.errno in _WRITE_ERRNOS:
            return err
        err = err.__cause__
    return None


def _dead_worker(err: BaseException) -> str | None:
    """Which collector worker died, when ``err`` comes from TorchRL's check on its worker processes (it raises
    ``RuntimeError`` naming the worker, or ``ValueError`` from ``Process.close`` while stopping the others)."""
    which = re.search(r"worker \d+ \(exit code -?\d+\)", str(err)) if _WORKER_DIED in str(err) else None
    if which:
        return which.group(0)
    tb = err.__traceback__
    while tb is not None:
        if tb.tb_frame.f_code.co_name == "_check_for_faulty_process":
            return str(tb.tb_frame.f_locals.get("failed") or "a worker exited")
        tb = tb.tb_next
    return None


def _exit_line(message: str, code: int, *, debug: bool, err: BaseException) -> None:
    if debug:
        raise err
    sys.stderr.write(f"error: {message}\n(add --debug for the traceback; exit code {code})\n")
    raise SystemExit(code)


def run_cli(main: Callable[[list[str]], Any], argv: Sequence[str] | None = None) -> None:
    """Run a recipe's ``main`` as a command: every failure the user can act on ends in one line and a stated exit
    code (``--debug``: the traceback instead).

    * 2: a user error (bad override, unusable run directory, a refused file); a run directory created by a run that
      failed before its first checkpoint is removed;
    * 3: a write failed (disk full, quota, read-only or unwritable directory), at start or while checkpointing;
    * 4: a collector worker process died;
    * 0: a graceful stop (SIGTERM/SIGINT) after its checkpoint; the line saying how to resume is logged.

    3 and 4 name the cause, the last intact checkpoint (TorchRL publishes a checkpoint with a rename, so an
    interrupted write leaves the previous one as it was) and the command that resumes.
    """
    argv = list(sys.argv[1:] if argv is None else argv)
    debug = "--debug" in argv
    argv = [a for a in argv if a != "--debug"]
    configure_logging()
    command = resume_command([sys.argv[0], *argv])
    try:
        main(argv)
    except GracefulStop:
        release_runs()
        raise
    except (ValueError, FileNotFoundError, RunDirError, CheckpointWriteError, OSError, RuntimeError) as err:
        io_error = _write_error(err)
        worker = _dead_worker(err)
        if io_error is None and worker is None and not isinstance(err, (ValueError, FileNotFoundError, RunDirError)):
            raise
        last = last_checkpoint()
        release_runs(failed=True)
        if io_error is None and worker is None:
            fail(err, debug=debug)
        where = f"the last checkpoint {last} is intact" if last else ""
        if worker:
            cause, code = f"a collector worker process died ({worker})", EXIT_WORKER
        elif isinstance(err, CheckpointWriteError):
            cause, where, code = str(err), "", EXIT_WRITE
        else:
            cause, code = f"a write failed: {os_error_reason(io_error)}", EXIT_WRITE
        fix = "Free space or fix the directory, then resume" if code == EXIT_WRITE else "Resume"
        message = f"{'; '.join(p for p in (cause, where) if p)}. {fix} with: {command}"
        _exit_line(message, code, debug=debug, err=err)
