"""Issue 13, run directories: lock, fresh-over-finished, resume config check, graceful SIGTERM stop."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest

from tests.recipes._adversarial import assert_same, read_component
from tests.reliability.conftest import GAIL_TINY
from torchrl_irl.config import ConfigError, schema_of
from torchrl_irl.config.render import recipe_config_class, typed_recipes
from torchrl_irl.trainers import GracefulStop, RunDirError
from torchrl_irl.trainers.rundir import RunDirLock

RUN = "gail_Pendulum-v1_seed0"
ROOT = Path(__file__).resolve().parents[2]


def test_second_run_into_a_locked_run_dir_fails_at_once_naming_the_pid(gail_run, tmp_path, recipe_module):
    log_dir, args = gail_run(tmp_path)
    code = (
        "import sys, time; from torchrl_irl.trainers.rundir import RunDirLock; "
        f"lock = RunDirLock({str(log_dir / RUN)!r}); print('locked', flush=True); time.sleep(120)"
    )
    holder = subprocess.Popen(
        [sys.executable, "-c", code],
        cwd=ROOT,
        env={**os.environ, "PYTHONPATH": str(ROOT)},
        stdout=subprocess.PIPE,
        text=True,
    )
    try:
        assert holder.stdout.readline().strip() == "locked"
        t0 = time.perf_counter()
        with pytest.raises(RunDirError, match=f"in use by another run \\(PID {holder.pid}"):
            recipe_module("gail").main([*args, "total_frames=768", "resume=true"])
        assert time.perf_counter() - t0 < 10
    finally:
        holder.kill()
        holder.wait()
    summary = recipe_module("gail").main([*args, "total_frames=768", "resume=true"])  # the holder is gone
    assert summary["env_steps"] == 768


def test_a_run_that_raised_in_this_process_does_not_block_the_next(tmp_path, recipe_module):
    mod = recipe_module("gcl")
    with pytest.raises(ValueError, match="horizon"):
        mod.main(["horizon=500", f"log_dir={tmp_path}"])  # fails after its RunContext took the lock
    with pytest.raises(ValueError, match="horizon"):
        mod.main(["horizon=500", f"log_dir={tmp_path}"])  # not "in use by another run"


def test_lock_is_released_when_the_holder_dies(tmp_path):
    code = f"from torchrl_irl.trainers.rundir import RunDirLock; RunDirLock({str(tmp_path)!r}); import os; os._exit(0)"
    subprocess.run([sys.executable, "-c", code], check=True, cwd=ROOT, env={**os.environ, "PYTHONPATH": str(ROOT)})
    RunDirLock(tmp_path).release()  # no error: the dead holder's lock is gone


def test_fresh_run_into_a_finished_run_refuses_then_overwrite_moves_it_aside(gail_run, tmp_path, recipe_module):
    log_dir, args = gail_run(tmp_path)
    old_summary = (log_dir / RUN / "summary.json").read_text()
    with pytest.raises(RunDirError, match="already holds a run.*resume=true.*overwrite=true"):
        recipe_module("gail").main([*args, "total_frames=256"])
    assert (log_dir / RUN / "summary.json").read_text() == old_summary  # untouched
    summary = recipe_module("gail").main([*args, "total_frames=256", "overwrite=true"])
    assert summary["env_steps"] == 256
    (aside,) = log_dir.glob(f"{RUN}.old-*")
    assert (aside / "summary.json").read_text() == old_summary  # moved, not deleted
    assert len(list((aside / "checkpoints").glob("checkpoint-*"))) == 2


def _with(args: list[str], *changes: str) -> list[str]:
    """``args`` with each change's key set to the change's value (a typed config takes a key once)."""
    keys = {c.split("=")[0] for c in changes}
    return [a for a in args if a.split("=")[0] not in keys] + list(changes)


@pytest.mark.parametrize("change", ["seed=1", "max_kl=0.05", "critic_lr=0.01", "env=CartPole-v1"])
def test_resume_with_result_changing_keys_refuses_listing_them(gail_run, tmp_path, recipe_module, change):
    log_dir, args = gail_run(tmp_path)
    (log_dir / RUN / "config.yaml").write_text("marker\n")
    key = change.split("=")[0]
    # (another env also changes the keys derived from it, e.g. absorbing_state: listed too)
    with pytest.raises(ConfigError, match=f"other settings that change the result \\((.*; )?{key}: checkpoint"):
        recipe_module("gail").main(_with(args, f"run_name={RUN}", change, "total_frames=768", "resume=true"))
    assert (log_dir / RUN / "config.yaml").read_text() == "marker\n"  # config.yaml not overwritten


def test_resume_override_allows_a_deliberate_change_and_records_it(gail_run, tmp_path, recipe_module):
    log_dir, args = gail_run(tmp_path)
    summary = recipe_module("gail").main(
        [*args, "max_kl=0.05", "resume_override=[max_kl]", "total_frames=768", "resume=true"]
    )
    saved = json.loads((log_dir / RUN / "summary.json").read_text())
    assert saved["resume_overrides"] == {"max_kl": {"checkpoint": 0.02, "now": 0.05}}
    assert summary["env_steps"] == 768


def test_budget_keys_may_grow_on_resume(gail_run, tmp_path, recipe_module):
    log_dir, args = gail_run(tmp_path)
    summary = recipe_module("gail").main(
        _with(args, "total_frames=768", "eval_interval=1024", "checkpoint_interval=512", "resume=true")
    )
    assert summary["env_steps"] == 768


def test_resume_maybe_is_refused_before_anything_is_built(tmp_path, recipe_module):
    with pytest.raises(ConfigError, match="resume: expected a boolean: true or false, got resume=maybe"):
        recipe_module("gail").main([*GAIL_TINY, "resume=maybe", f"log_dir={tmp_path}"])
    assert not any(tmp_path.iterdir())


def _signal_after_first_checkpoint(ckpt_dir: Path, sig: int) -> threading.Thread:
    def watch() -> None:
        deadline = time.monotonic() + 120
        while time.monotonic() < deadline and not list(ckpt_dir.glob("checkpoint-*")):
            time.sleep(0.01)
        os.kill(os.getpid(), sig)

    thread = threading.Thread(target=watch, daemon=True)
    thread.start()
    return thread


@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGINT], ids=["SIGTERM", "SIGINT"])
def test_sigterm_mid_run_checkpoints_and_resumes_bitwise(tmp_path, recipe_module, sig):
    """SIGTERM (or SIGINT) while training: a checkpoint at the next safe point, GracefulStop (exit 0); resuming gives the
    same parameters, optimisers and RNG, bit for bit, as an uninterrupted run."""
    mod = recipe_module("gail")
    args = [*GAIL_TINY, "policy_optimizer=ppo", "total_frames=1024"]
    mod.main([*args, f"log_dir={tmp_path / 'straight'}"])
    stopped = tmp_path / "stopped"
    # the handlers the run found (pytest started as a background job inherits SIGINT ignored, not the default)
    before = {s: signal.getsignal(s) for s in (signal.SIGTERM, signal.SIGINT)}
    thread = _signal_after_first_checkpoint(stopped / RUN / "checkpoints", sig)
    name = signal.Signals(sig).name
    with pytest.raises(GracefulStop, match=f"stopped on {name} at step .*Resume with: .*resume=true") as stop:
        mod.main([*args, f"log_dir={stopped}"])
    thread.join()
    assert stop.value.code == 0
    assert {s: signal.getsignal(s) for s in before} == before  # handlers restored
    resumed = mod.main([*args, "resume=true", f"log_dir={stopped}"])
    assert resumed["env_steps"] == 1024 and resumed["env_steps_this_session"] < 1024
    for name in ("actor", "critic", "discriminator", "discriminator_optim", "rng", "collector", "reward_transform"):
        assert_same(read_component(tmp_path / "straight" / RUN, name), read_component(stopped / RUN, name), name)


def test_sigterm_to_the_recipe_process_exits_0_with_the_resume_line(tmp_path):
    cmd = [
        sys.executable,
        str(ROOT / "recipes/gail/train.py"),
        *GAIL_TINY,
        "total_frames=100000",
        f"log_dir={tmp_path}",
    ]
    proc = subprocess.Popen(
        cmd, cwd=tmp_path, env={**os.environ, "PYTHONPATH": str(ROOT)}, stderr=subprocess.PIPE, text=True
    )
    ckpt_dir = tmp_path / RUN / "checkpoints"
    deadline = time.monotonic() + 180
    while time.monotonic() < deadline and not list(ckpt_dir.glob("checkpoint-*")) and proc.poll() is None:
        time.sleep(0.05)
    proc.send_signal(signal.SIGTERM)
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 0, err[-2000:]
    assert "Resume with: python" in err and "resume=true" in err
    assert "Traceback" not in err


def test_cli_help_lists_every_key_with_type_default_and_comment():
    out = subprocess.run(
        [sys.executable, str(ROOT / "recipes/gail/train.py"), "--help"],
        capture_output=True,
        text=True,
        env={**os.environ, "PYTHONPATH": str(ROOT)},
        timeout=60,
    )
    assert out.returncode == 0
    from tests.recipes.conftest import load_recipe
    from torchrl_irl.config import schema_of

    for key in schema_of(load_recipe("gail").Config).keys:  # a typed recipe: every command-line name
        assert f"  {key} " in out.stdout, key
    assert "policy_optimizer" in out.stdout and "trpo | ppo" in out.stdout
    assert "# first N episodes of the demo set" in out.stdout


@pytest.mark.parametrize(
    ("override", "message"),
    [
        ("total_frames=abc", "total_frames: expected an integer.*got total_frames=abc"),
        ("total_frames=-5", "total_frames: expected int, in \\[1, inf\\), got total_frames=-5 \\(out of range\\)"),
        ("seed=1.5", "seed: expected an integer.*got seed=1.5"),
        ("hidden_sizes=abc", "hidden_sizes: expected a list.*got hidden_sizes=abc"),
        ("resume=maybe", "resume: expected a boolean: true or false, got resume=maybe"),
        ("env=HalfCheeta-v5", "gymnasium does not know this id.*HalfCheetah-v5"),
        ("num_demo=3", "unknown config key.*Did you mean num_demos"),
        ("--helpme", "expected key=value"),
    ],
)
def test_cli_user_errors_print_one_line_and_exit_2_before_heavy_imports(tmp_path, override, message):
    import re

    out = subprocess.run(
        [sys.executable, str(ROOT / "recipes/gail/train.py"), override, f"log_dir={tmp_path}"],
        capture_output=True,
        text=True,
        env={**os.environ, "PYTHONPATH": str(ROOT)},
        timeout=60,
    )
    assert out.returncode == 2
    assert re.search(message, out.stderr.splitlines()[0]), out.stderr
    assert "Traceback" not in out.stderr
    assert not any(tmp_path.iterdir())  # no run directory


def test_cli_debug_shows_the_traceback(tmp_path):
    out = subprocess.run(
        [sys.executable, str(ROOT / "recipes/gail/train.py"), "seed=1.5", "--debug"],
        capture_output=True,
        text=True,
        env={**os.environ, "PYTHONPATH": str(ROOT)},
        timeout=60,
    )
    assert out.returncode != 0 and "Traceback" in out.stderr and "ConfigError" in out.stderr


def test_cli_missing_expert_exits_2_and_leaves_no_run_dir(tmp_path):
    log_dir = tmp_path / "runs"  # created by the run: removed again, as nothing was saved (no expert ships for Pusher)
    out = subprocess.run(
        [sys.executable, str(ROOT / "recipes/gail/train.py"), "env=Pusher-v5", f"log_dir={log_dir}", "progress=false"],
        capture_output=True,
        text=True,
        env={**os.environ, "PYTHONPATH": str(ROOT)},
        timeout=180,
    )
    assert out.returncode == 2, out.stderr[-2000:]
    assert "no expert" in out.stderr and "Traceback" not in out.stderr
    assert not log_dir.exists()


# typed recipes answer --help from their Config class (tests/config/test_typed_config.py checks them)
ALL_RECIPES = sorted(
    p.parent.name for p in (ROOT / "recipes").glob("*/train.py") if p not in typed_recipes(ROOT / "recipes")
)


@pytest.mark.parametrize("name", ALL_RECIPES)
def test_every_recipe_answers_help_and_bad_overrides_without_importing_torch(name):
    path = ROOT / "recipes" / name / "train.py"
    code = (  # the script run as `python recipes/<name>/train.py ARGS` would run it
        "import runpy, sys\n"
        f"path = {str(path)!r}\n"
        "for argv in (['--help'], ['seed=1.5']):\n"
        "    sys.argv = [path, *argv]\n"
        "    try:\n"
        "        runpy.run_path(path, run_name='__main__')\n"
        "    except SystemExit as e:\n"
        "        print('exit', e.code)\n"
        "print('torch imported:', 'torch' in sys.modules)\n"
    )
    out = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, env={**os.environ, "PYTHONPATH": str(ROOT)}
    )
    assert out.stdout.count("exit 0") == 1 and out.stdout.count("exit 2") == 1, out.stdout + out.stderr
    assert "torch imported: False" in out.stdout
    assert "seed: expected an integer" in out.stderr
    if path in typed_recipes(ROOT / "recipes"):
        keys = list(schema_of(recipe_config_class(path)).keys)
    else:
        from omegaconf import OmegaConf

        keys = list(OmegaConf.load(path.with_name("config.yaml")))
    for key in keys:
        assert f"  {key} " in out.stdout, (name, key)
