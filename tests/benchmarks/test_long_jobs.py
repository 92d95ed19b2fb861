"""A killed benchmark, rerun with the same command, continues where it stopped (``benchmarks/_common.py``: Cells).

The runner (``benchmarks/bc.py``, two tiny BC cells on Pendulum-v1) is killed with SIGKILL once the first cell is
finished and the second has written a checkpoint; the same command then keeps the first cell as it was, resumes the
second from its checkpoint, and the raw JSON holds every cell once.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[2]
STEPS = 1200  # the second cell is killed at its first checkpoints, well before its end


def _command(root: Path) -> list[str]:
    return [
        sys.executable,
        str(REPO / "benchmarks" / "bc.py"),
        "--envs", "Pendulum-v1", "--demos", "2", "--seeds", "0", "1",
        "--num-steps", str(STEPS), "--root", str(root),
        "--extra", "checkpoint_interval=100", "val_interval=500", "hidden_sizes=[16,16]", "batch_size=32",
        "final_eval_episodes=2",
    ]  # fmt: skip


def _env() -> dict[str, str]:
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join([str(REPO), env.get("PYTHONPATH", "")])
    env.pop("TORCHRL_IRL_BENCH_ROOT", None)
    return env


def _checkpoints(run: Path) -> list[int]:
    folder = run / "checkpoints"
    return sorted(int(p.name.rsplit("-", 1)[-1]) for p in folder.glob("checkpoint-*")) if folder.is_dir() else []


def test_a_killed_benchmark_continues_where_it_stopped(tmp_path):
    cells = tmp_path / "runs" / "bc"
    first, second = cells / "bc_Pendulum-v1_2demos_seed0", cells / "bc_Pendulum-v1_2demos_seed1"
    proc = subprocess.Popen(_command(tmp_path), cwd=tmp_path, env=_env(), start_new_session=True,
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)  # fmt: skip
    deadline = time.monotonic() + 240
    try:
        while not ((first / "cell.json").exists() and _checkpoints(second / "run")):
            assert proc.poll() is None, f"the runner ended before it could be killed: {proc.stderr.read()[-2000:]}"
            assert time.monotonic() < deadline, "the runner made no checkpoint of its second cell in time"
            time.sleep(0.02)
        os.killpg(proc.pid, signal.SIGKILL)  # mid-cell: no handler runs, nothing is flushed
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
        proc.wait()
    assert proc.returncode == -signal.SIGKILL
    assert not (second / "cell.json").exists(), "the second cell finished before the kill: raise STEPS"
    kept = (first / "cell.json").read_text()
    first_summary = (first / "run" / "summary.json").stat().st_mtime_ns
    killed_at = max(_checkpoints(second / "run"))
    assert 0 < killed_at < STEPS

    done = subprocess.run(_command(tmp_path), cwd=tmp_path, env=_env(), capture_output=True, text=True, timeout=600)
    assert done.returncode == 0, done.stderr[-3000:]

    assert (first / "cell.json").read_text() == kept, "a finished cell was run again"
    assert (first / "run" / "summary.json").stat().st_mtime_ns == first_summary
    record = json.loads((second / "cell.json").read_text())
    assert record["cell"]["attempts"] == 2
    assert record["cell"]["resumed_from_step"] is not None and record["cell"]["resumed_from_step"] >= killed_at
    assert record["steps"] == STEPS
    attempts = json.loads((second / "attempts.json").read_text())
    assert [s["resumed_from_step"] for s in attempts] == [None, record["cell"]["resumed_from_step"]]
    assert record["cell"]["wall_time_s"] >= record["cell"]["wall_time_s_last_attempt"] > 0
    for key in ("cpu", "cores", "torch", "torchrl"):
        assert record["cell"]["machine"][key]
    assert record["cell"]["commit"]

    raw = json.loads((tmp_path / "bc_raw.json").read_text())
    assert sorted((r["env"], r["num_demos"], r["seed"]) for r in raw) == [("Pendulum-v1", 2, 0), ("Pendulum-v1", 2, 1)]
    table = (tmp_path / "bc.md").read_text()
    assert "| Pendulum-v1 | 2 |" in table and "1 cells run by this invocation, 1 finished ones kept" in table


def test_the_results_root_comes_from_the_flag_then_the_environment(tmp_path, monkeypatch):
    sys.path.insert(0, str(REPO / "benchmarks"))
    try:
        import _common
    finally:
        sys.path.remove(str(REPO / "benchmarks"))
    monkeypatch.delenv(_common.ROOT_ENV, raising=False)
    assert _common.results_root(None) == _common.RESULTS
    monkeypatch.setenv(_common.ROOT_ENV, str(tmp_path / "env"))
    assert _common.results_root(None) == tmp_path / "env"
    assert _common.results_root(str(tmp_path / "flag")) == tmp_path / "flag"
    (tmp_path / "file").write_text("")
    with pytest.raises(SystemExit, match="is a file"):
        _common.results_root(str(tmp_path / "file"))
    assert _common.cell_id("gail", "dm_control/cheetah-run", "seed0") == "gail_dm_control-cheetah-run_seed0"


def test_each_attempt_records_the_code_it_started_from(tmp_path, monkeypatch):
    """A cell runs in a subprocess that reads the checkout as it is at the cell's start: its commit is that one,
    not the one the runner started from (the checkout may move while a long benchmark runs)."""
    sys.path.insert(0, str(REPO / "benchmarks"))
    try:
        import _common
    finally:
        sys.path.remove(str(REPO / "benchmarks"))
    cells = _common.Cells("probe", tmp_path)
    monkeypatch.setattr(_common, "commit", lambda: "1111111")
    first = cells.begin("a")
    first.close()
    monkeypatch.setattr(_common, "commit", lambda: "2222222")
    row = cells.begin("a").finish({"score": 1.0})
    assert row["cell"]["commit"] == "2222222" and row["cell"]["commits"] == ["1111111", "2222222"]
