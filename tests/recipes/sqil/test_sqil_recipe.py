"""recipes/sqil: a run killed with SIGKILL resumes bit for bit (agent replay included), the demos' env reward is
never read, a key of the learner the env's actions do not train is refused (before torch loads), and SQIL learns
Pendulum-v1 (SAC) and CartPole-v1 (soft Q-learning) from one demonstration."""

from __future__ import annotations

import json
import math
import os
import re
import signal
import subprocess
import sys
import textwrap
import time

import pytest
from torchrl.checkpoint import Checkpoint

from tests.recipes._adversarial import assert_same, latest_checkpoint, poisoned_expert_root, read_component
from tests.recipes.conftest import ROOT, TINY_SQIL, read_scalars, tb_event_files
from torchrl_irl.config import ConfigError

TINY = TINY_SQIL

# Run the recipe in a child process that SIGKILLs itself (no handler runs, nothing is flushed) at ``kill_at``
# frames, after the checkpoint of ``kill_at - 50`` and before the next one.
KILLER = textwrap.dedent(
    """
    import os, signal, sys
    from tests.recipes.conftest import load_recipe
    from torchrl_irl.trainers.sqil import SQILTrainer

    kill_at = int(sys.argv[1])
    end_step = SQILTrainer.end_step

    def killed(self, previous, metrics):
        stop = end_step(self, previous, metrics)
        if self.state.step == kill_at:
            os.kill(os.getpid(), signal.SIGKILL)
        return stop

    SQILTrainer.end_step = killed
    load_recipe("sqil").main(sys.argv[2:])
    """
)


def _agent_replay(run_dir, capacity: int = 400):
    """The run's checkpointed agent replay, restored (integrity-checked) into a live TorchRL buffer."""
    from torchrl.data import LazyTensorStorage, ReplayBuffer

    from torchrl_irl.rewards.sqil import ConstantReward
    from torchrl_irl.trainers.rundir import VerifiedAdapter

    buffer = ReplayBuffer(storage=LazyTensorStorage(capacity), transform=ConstantReward(0.0))
    path = next((latest_checkpoint(run_dir) / "components").glob("*-agent_replay"))
    VerifiedAdapter.for_component(buffer).load(
        buffer, path, map_location=None, tensor_load_kwargs={}, args=(), kwargs={}
    )
    return buffer


@pytest.mark.parametrize("env", ["Pendulum-v1", "CartPole-v1"])
def test_sqil_resume_after_sigkill_equals_uninterrupted(recipe, tmp_path, env):
    """300 frames straight == a run SIGKILLed at 250 frames (last checkpoint: 200) then resumed to 300: networks,
    optimisers, agent replay, collector, RNG and counters, bitwise. Also the smoke run (TensorBoard, summary) on
    demos whose env reward is NaN (never read: the losses stay finite)."""
    mod = recipe("sqil")
    args = [*TINY, f"env={env}", f"demo_root={poisoned_expert_root(tmp_path, env)}", "total_frames=300"]
    straight = mod.main([*args, f"log_dir={tmp_path / 'straight'}"])
    stopped = tmp_path / "stopped"
    child = subprocess.run(
        [sys.executable, "-c", KILLER, "250", *args, f"log_dir={stopped}"],
        cwd=ROOT,
        env={**os.environ, "PYTHONPATH": str(ROOT)},
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert child.returncode == -signal.SIGKILL, child.stderr[-3000:]
    run = f"sqil_{env}_seed0"
    assert latest_checkpoint(stopped / run).name.endswith("200")  # the kill came after it, before the next
    resumed = mod.main([*args, "resume=true", f"log_dir={stopped}"])
    assert straight["env_steps"] == resumed["env_steps"] == 300 and resumed["env_steps_this_session"] == 100
    assert straight["updates"] == resumed["updates"] == 100  # (300 − 100 warm-up) · 0.5
    assert straight["eval_curve"] == resumed["eval_curve"]
    assert straight["absorbing_entries"] == resumed["absorbing_entries"]
    assert (straight["absorbing_entries"] > 0) == (env == "CartPole-v1")  # the random warm-up drops the pole
    assert (
        math.isfinite(straight["final_eval_return"]) and straight["final_eval_return"] == resumed["final_eval_return"]
    )
    a, b = tmp_path / "straight" / run, stopped / run
    assert tb_event_files(a) and json.loads((a / "summary.json").read_text())["learner"] == straight["learner"]
    loss_tag = "softq/loss_qvalue" if env == "CartPole-v1" else "sac/loss_qvalue"
    values = read_scalars(a)[loss_tag]
    assert values and all(math.isfinite(v) for _, v in values)
    names = set(Checkpoint.manifest(latest_checkpoint(a))["components"])
    assert {"agent_replay", "collector", "rng", "state", "obs_norm"} <= names
    for name in names:
        if name == "agent_replay":
            ra, rb = _agent_replay(a), _agent_replay(b)
            assert len(ra) == len(rb) == 300 + straight["absorbing_entries"]  # CartPole: one row per fall
            assert_same(ra.storage[: len(ra)].to_dict(), rb.storage[: len(rb)].to_dict(), name)
            assert_same(ra.state_dict()["_writer"], rb.state_dict()["_writer"], name)
            continue
        sa, sb = read_component(a, name), read_component(b, name)
        if name == "state":
            sa.pop("wall_time_s"), sb.pop("wall_time_s")
        assert_same(sa, sb, name)


#: (overrides, the refusal's start): SAC's keys on discrete actions, soft Q-learning's on continuous ones.
OTHER_LEARNERS_KEYS = [
    (
        ["env=CartPole-v1", "alpha_init=0.3"],
        "alpha_init=0.3: CartPole-v1 has 2 discrete actions, where SQIL's learner is soft Q-learning, which does not "
        "read it; leave alpha_init at the default (alpha_init=1.0",
    ),
    (
        ["env=Pendulum-v1", "soft_q_alpha=0.1"],
        "soft_q_alpha=0.1: Pendulum-v1 has continuous actions, where SQIL's learner is SAC, which does not read it; "
        "leave soft_q_alpha at the default (soft_q_alpha=0.01",
    ),
]


@pytest.mark.parametrize(("overrides", "message"), OTHER_LEARNERS_KEYS, ids=["discrete", "continuous"])
def test_sqil_refuses_the_other_learners_keys_before_torch_loads(overrides, message):
    """The command line: one ``error:`` line naming the key, the learner and the fix, exit 2, torch not imported."""
    code = (
        "import runpy, sys\n"
        f"sys.argv = ['train.py', *{overrides!r}]\n"
        "try:\n    runpy.run_path('recipes/sqil/train.py', run_name='__main__')\n"
        "except SystemExit as e:\n    print(e.code, 'torch' in sys.modules)\n"
    )
    t0 = time.perf_counter()
    out = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True, timeout=60)
    assert out.stdout.split() == ["2", "False"], out.stdout + out.stderr
    errors = [line for line in out.stderr.splitlines() if line.startswith("error:")]
    assert len(errors) == 1 and errors[0].startswith(f"error: {message}"), out.stderr
    assert time.perf_counter() - t0 < 20


@pytest.mark.parametrize(("overrides", "message"), OTHER_LEARNERS_KEYS, ids=["discrete", "continuous"])
def test_sqil_main_refuses_the_other_learners_keys_before_the_demos_load(recipe, tmp_path, overrides, message):
    """``main`` (``torchrl-irl sqil``, a notebook): the same refusal from the config, before anything is built."""
    with pytest.raises(ConfigError, match=re.escape(message)):
        recipe("sqil").main([*TINY, *overrides, "total_frames=200", f"log_dir={tmp_path}"])
    assert not list(tmp_path.iterdir())  # no run directory: refused before the run starts


def _learn(recipe, tmp_path, env: str, seed: int, total_frames: int) -> dict:
    return recipe("sqil").main(
        [
            f"env={env}",
            f"seed={seed}",
            "num_demos=1",
            f"total_frames={total_frames}",
            "init_random_frames=500",
            "hidden_sizes=[64,64]",
            "batch_size=128",
            "lr=1e-3",
            f"buffer_size={total_frames}",
            "eval_interval=100000",
            "final_eval_episodes=5",
            "checkpoint_interval=100000",
            "progress=false",
            f"log_dir={tmp_path}",
        ]
    )


@pytest.mark.parametrize("seed", [0, pytest.param(1, marks=pytest.mark.slow), pytest.param(2, marks=pytest.mark.slow)])
def test_sqil_learns_pendulum_from_one_demo(recipe, tmp_path, seed):
    """SAC on the balanced replay, 1 demo (200 transitions), 4000 env steps (500 random, then 3500 SAC steps):
    >= 0.5 expert-normalised (random: 0, the shipped expert: 1).

    Final scores (5 episodes), seeds 0 / 1 / 2: 0.930 / 0.927 / 0.658, 1.8-2.2 min wall each on the shared 2-core
    machine at load 11 (``python benchmarks/sqil.py --case pendulum-check``, the same settings). Seed 0 runs in the
    default suite, seeds 1 and 2 with ``-m slow``.
    """
    summary = _learn(recipe, tmp_path, "Pendulum-v1", seed, 4000)
    assert summary["learner"] == "sac" and summary["updates"] == 3500
    assert summary["normalized_score"] >= 0.5, summary["normalized_score"]


@pytest.mark.parametrize("seed", [0, pytest.param(1, marks=pytest.mark.slow), pytest.param(2, marks=pytest.mark.slow)])
def test_sqil_learns_cartpole_from_one_demo(recipe, tmp_path, seed):
    """Soft Q-learning on the balanced replay, 1 demo (500 transitions), 2000 env steps (500 random, then 1500
    updates): >= 0.9 expert-normalised. The 500 random warm-up frames fall about 20 times (absorbing rows,
    reward 0): the agent learns that falling is what the expert never does.

    Final scores, seeds 0 / 1 / 2: 1.0 / 1.0 / 1.0, about 1 min wall each at load 11
    (``python benchmarks/sqil.py --case cartpole-check``).
    """
    summary = _learn(recipe, tmp_path, "CartPole-v1", seed, 2000)
    assert summary["learner"] == "soft_q" and summary["saw_termination"] and summary["absorbing_entries"] > 0
    assert summary["normalized_score"] >= 0.9, summary["normalized_score"]
