"""Issue 26 (items 1 and 4): every path a run writes stays inside its root, and every refusal is one line.

* ``run_name`` is one safe path component (``~`` as the shell expands it, absolute paths, ``..`` refused with the
  reason); ``overwrite=true`` moves only a directory holding the run marker;
* ``log_dir`` that is a file or read-only, a disk full while checkpointing, a dead collector worker: one ``error:``
  line naming the cause and how to resume, a stated exit code, the checkpoint on disk intact.
"""

from __future__ import annotations

import errno
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from omegaconf import OmegaConf

from tests.reliability.conftest import GAIL_TINY
from torchrl_irl.trainers import rundir
from torchrl_irl.trainers.common import EXIT_WORKER, EXIT_WRITE, RunContext, release_runs
from torchrl_irl.trainers.exits import run_cli
from torchrl_irl.trainers.rundir import RUN_MARKER, RunDirError, intact_checkpoints, verify_checkpoint

ROOT = Path(__file__).resolve().parents[2]
RUN = "gail_Pendulum-v1_seed0"


def _cfg(log_dir: Path, **kw):
    base = {
        "env": "Pendulum-v1",
        "seed": 0,
        "log_dir": str(log_dir),
        "run_name": None,
        "checkpoint_dir": None,
        "resume": False,
        "overwrite": False,
        "resume_override": [],
        "checkpoint_interval": 1,
    }
    return OmegaConf.create({**base, **kw})


def _listing(path: Path) -> list[str]:
    return sorted(p.name for p in path.iterdir()) if path.exists() else []


@pytest.mark.parametrize(
    ("run_name", "reason"),
    [
        (str(Path.home()), "path separator"),  # run_name=~ after the shell expanded it
        ("~", "home directory"),  # quoted: run_name='~'
        ("~root", "home directory"),
        ("/tmp/elsewhere", "path separator"),
        ("../x", "path separator"),
        ("..", "not a directory name"),
        ("a/b", "path separator"),
        ("", "empty"),
        ("   ", "empty"),
        ("bad\nname", "control characters"),
        ("x" * 201, "characters long"),
    ],
)
def test_run_name_must_be_one_safe_directory_name(tmp_path, run_name, reason):
    home_before = _listing(Path.home())
    with pytest.raises(RunDirError, match=rf"run_name=.*{reason}.*log_dir="):
        RunContext(_cfg(tmp_path / "logs", run_name=run_name), "gail")
    assert _listing(tmp_path) == []  # nothing was created, not even log_dir
    assert _listing(Path.home()) == home_before


def test_the_recipe_refuses_run_name_tilde_with_one_line_and_exit_2(tmp_path, capsys):
    from tests.recipes.conftest import load_recipe

    gail = load_recipe("gail")
    with pytest.raises(SystemExit) as exit_info:
        run_cli(gail.main, [*GAIL_TINY, f"run_name={Path.home()}", f"log_dir={tmp_path}"])
    assert exit_info.value.code == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err[0].startswith("error: run_name=") and len(err) == 2 and "Traceback" not in "".join(err)


def test_a_run_directory_is_created_with_the_marker_and_resolved_paths(tmp_path, caplog):
    import logging

    with caplog.at_level(logging.INFO):
        run = RunContext(_cfg(tmp_path / "a" / ".." / "logs", seed=3), "gail")
    try:
        assert run.run_dir == (tmp_path / "logs" / "gail_Pendulum-v1_seed3").resolve()
        assert (run.run_dir / RUN_MARKER).is_file()
        assert f"run directory {run.run_dir}, checkpoints in {run.run_dir / 'checkpoints'}" in caplog.text
    finally:
        run.close()


def test_overwrite_never_moves_a_directory_without_the_run_marker(tmp_path):
    """A directory that looks like a run (summary.json, checkpoints/) but was not made by one -- a home directory
    with .ssh, say -- is refused by overwrite=true and left exactly as it was."""
    victim = tmp_path / "logs" / "home"
    (victim / ".ssh").mkdir(parents=True)
    (victim / ".ssh" / "id_ed25519").write_text("secret")
    (victim / "summary.json").write_text("{}")
    (victim / "checkpoints").mkdir()
    before = sorted(str(p.relative_to(victim)) for p in victim.rglob("*"))
    with pytest.raises(RunDirError, match=rf"holds no {RUN_MARKER} marker.*left as it is"):
        RunContext(_cfg(tmp_path / "logs", run_name="home", overwrite=True), "gail")
    release_runs()
    after = sorted(str(p.relative_to(victim)) for p in victim.rglob("*") if p.name != ".lock")
    assert after == before and _listing(tmp_path / "logs") == ["home"]


def test_overwrite_moves_a_marked_run_aside(gail_run, tmp_path, recipe_module):
    log_dir, args = gail_run(tmp_path, frames=256)
    assert (log_dir / RUN / RUN_MARKER).is_file()
    recipe_module("gail").main([*args, "total_frames=256", "overwrite=true"])
    assert len(list(log_dir.glob(f"{RUN}.old-*"))) == 1


def test_log_dir_that_is_a_file_is_one_line_exit_2(tmp_path, capsys, recipe_module):
    f = tmp_path / "file"
    f.write_text("x")
    with pytest.raises(SystemExit) as exit_info:
        run_cli(recipe_module("gail").main, [*GAIL_TINY, f"log_dir={f}"])
    assert exit_info.value.code == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err[0] == f"error: log_dir={f}: {f} is a file, not a directory. Pick a directory with log_dir=..."
    assert f.read_text() == "x"


def test_read_only_log_dir_is_one_line_exit_3(tmp_path, capsys, recipe_module, monkeypatch):
    ro = tmp_path / "ro"
    ro.mkdir()
    ro.chmod(0o555)
    if os.geteuid() == 0:  # root ignores the mode bits: the kernel's answer for a read-only directory, simulated
        real_mkdir = os.mkdir

        def mkdir(path, *args, **kwargs):
            if Path(path).is_relative_to(ro):
                raise PermissionError(errno.EACCES, "Permission denied", str(path))
            return real_mkdir(path, *args, **kwargs)

        monkeypatch.setattr(os, "mkdir", mkdir)
    try:
        with pytest.raises(SystemExit) as exit_info:
            run_cli(recipe_module("gail").main, [*GAIL_TINY, f"log_dir={ro}"])
    finally:
        ro.chmod(0o755)
    assert exit_info.value.code == EXIT_WRITE
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 2 and err[0].startswith("error: a write failed: Permission denied (EACCES")
    assert str(ro / RUN) in err[0] and "resume=true" in err[0]


def test_disk_full_while_checkpointing_is_one_line_exit_3_and_the_last_checkpoint_stays(
    gail_run, tmp_path, capsys, recipe_module, monkeypatch
):
    """ENOSPC in the middle of writing the checkpoint at 512 (one component written, the next fails) on a resumed
    run: exit 3, one line naming the cause, the intact checkpoint and the resume command; checkpoint-256 is intact,
    no staging leftovers, and the resume command then works."""
    log_dir, args = gail_run(tmp_path, frames=256)
    real = rundir.write_manifest
    calls = []

    def full_disk(path, **kwargs):
        if "checkpoint-000000000512" in str(path):
            calls.append(path)
            if len(calls) > 1:
                raise OSError(errno.ENOSPC, "No space left on device", str(path))
        return real(path, **kwargs)

    monkeypatch.setattr(rundir, "write_manifest", full_disk)
    with pytest.raises(SystemExit) as exit_info:
        run_cli(recipe_module("gail").main, [*args, "total_frames=512", "resume=true"])
    assert exit_info.value.code == EXIT_WRITE and len(calls) == 2
    err = capsys.readouterr().err.strip().splitlines()
    ckpt_dir = log_dir / RUN / "checkpoints"
    assert len(err) == 2, err
    assert err[0].startswith("error: writing the checkpoint at step 512 failed: disk full (ENOSPC")
    assert f"the last checkpoint {ckpt_dir / 'checkpoint-000000000256'} is intact" in err[0]
    assert err[0].endswith("resume=true") and "Free space" in err[0]
    assert [p.name for p in ckpt_dir.iterdir() if p.name.startswith("checkpoint-")] == ["checkpoint-000000000256"]
    assert not [p for p in ckpt_dir.iterdir() if ".stage-" in p.name]
    verify_checkpoint(ckpt_dir / "checkpoint-000000000256")
    monkeypatch.undo()
    summary = recipe_module("gail").main([*args, "total_frames=512", "resume=true"])
    assert summary["env_steps"] == 512 and summary["env_steps_this_session"] == 256


def _children(pid: int) -> list[int]:
    try:
        text = Path(f"/proc/{pid}/task/{pid}/children").read_text()
    except OSError:
        return []
    return [int(c) for c in text.split()]


def _cmdline(pid: int) -> str:
    try:
        return Path(f"/proc/{pid}/cmdline").read_bytes().replace(b"\0", b" ").decode()
    except OSError:
        return ""


@pytest.mark.slow  # two worker processes start under load in ~30 s; the kill and the exit take a few more
def test_a_dead_collector_worker_is_one_line_exit_4_and_the_checkpoint_stays(tmp_path):
    cmd = [
        sys.executable,
        str(ROOT / "recipes/gail/train.py"),
        *GAIL_TINY,
        "policy_optimizer=ppo",
        "collector=multisync",
        "num_workers=2",
        "total_frames=100000",
        f"log_dir={tmp_path}",
    ]
    proc = subprocess.Popen(
        cmd, cwd=tmp_path, env={**os.environ, "PYTHONPATH": str(ROOT)}, stderr=subprocess.PIPE, text=True
    )
    ckpt_dir = tmp_path / RUN / "checkpoints"
    deadline = time.monotonic() + 240
    while time.monotonic() < deadline and not list(ckpt_dir.glob("checkpoint-*")) and proc.poll() is None:
        time.sleep(0.1)
    workers = [c for c in _children(proc.pid) if "resource_tracker" not in _cmdline(c)]
    assert len(workers) >= 2, [_cmdline(c) for c in workers]
    os.kill(workers[0], signal.SIGKILL)
    _, err = proc.communicate(timeout=180)
    assert proc.returncode == EXIT_WORKER, err[-3000:]
    errors = [line for line in err.splitlines() if line.startswith("error:")]
    assert len(errors) == 1 and "Traceback" not in err, err[-3000:]
    assert "a collector worker process died (worker" in errors[0] and errors[0].endswith("resume=true")
    assert "is intact" in errors[0]
    assert intact_checkpoints(ckpt_dir, move_aside=False)
    time.sleep(1)
    assert not [w for w in workers if Path(f"/proc/{w}").exists() and "zombie" not in _status(w)]


def _status(pid: int) -> str:
    try:
        return Path(f"/proc/{pid}/status").read_text().lower()
    except OSError:
        return "zombie"
