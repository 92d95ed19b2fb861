"""recipes/gcl_ilqr: iLQR on the learned cost as GCL's sampler (Algorithm 1, line 6)."""

from __future__ import annotations

import json
import os
import signal
import threading
import time

import pytest

from tests.recipes._adversarial import assert_same, read_component
from tests.recipes.conftest import read_scalars
from torchrl_irl.data import available_experts
from torchrl_irl.trainers import GracefulStop

pytestmark = pytest.mark.skipif("Pendulum-v1" not in available_experts(), reason="Pendulum-v1 expert not shipped")

RUN = "gcl_ilqr_Pendulum-v1_seed0"

TINY = [
    "num_threads=1",
    "num_demos=3",
    "heldout_demos=2",
    "random_episodes=1",
    "demo_batch_size=3",
    "sample_batch_size=4",
    "num_cost_updates=2",
    "demo_density_steps=50",
    "cost_hidden_sizes=[16,16]",
    "ilqr_conditions=2",
    "ilqr_samples_per_condition=2",
    "ilqr_iterations=2",
    "final_eval_episodes=1",
    "progress=false",
]


def test_ilqr_sampler_on_an_env_without_dynamics_fails_clearly(recipe, tmp_path):
    train = recipe("gcl_ilqr")
    with pytest.raises(
        ValueError, match=r"env=HalfCheetah-v5: gcl_ilqr plans with iLQR through a dynamics source.*recipes/gcl"
    ):
        train.main(["env=HalfCheetah-v5", f"log_dir={tmp_path}"])
    assert not any(tmp_path.iterdir())
    with pytest.raises(ValueError, match="ilqr_init"):
        train.main(["ilqr_init=expert", f"log_dir={tmp_path}"])
    with pytest.raises(ValueError, match="ilqr_max_std"):
        train.main(["ilqr_max_std=0", f"log_dir={tmp_path}"])


def test_ilqr_sampler_run_counts_env_samples_and_logs(recipe, tmp_path):
    """2 iterations × 2 conditions × 2 rollouts × 200 steps = 1600 env samples; D_samp keeps all 8 trajectories."""
    summary = recipe("gcl_ilqr").main([*TINY, "total_frames=1600", f"log_dir={tmp_path}"])
    run_dir = tmp_path / RUN
    on_disk = json.loads((run_dir / "summary.json").read_text())
    assert on_disk["env_steps"] == summary["env_steps"] == 1600
    assert on_disk["sample_trajectories"] == 8 and on_disk["sampling_policies"] == 2 and on_disk["iterations"] == 2
    assert on_disk["model_steps"] > 0 and on_disk["sampler"] == "ilqr"
    for key in (
        "normalized_score",
        "final_eval_return",
        "reward_correlation",
        "bc_policy_score",
        "untrained_cost_planner_score",
        "curve",
    ):
        assert key in on_disk, key
    scalars = read_scalars(run_dir)
    wanted = {
        "cost/ess",
        "cost/loss_ioc",
        "ilqr/learned_cost",
        "ilqr/iterations",
        "sampler/action_std_mean",
        "train/episode_return",
        "final/normalized_score",
    }
    assert wanted <= set(scalars), wanted - set(scalars)


def test_ilqr_sampler_sigterm_then_resume_equals_uninterrupted(recipe, tmp_path):
    """3 iterations straight vs SIGTERM once the first checkpoint exists (GracefulStop after the iteration in
    progress, k = 1 or 2), then resume=true to 3: the cost network, its optimiser, the bank (every trajectory,
    controller set and log q table), the sampler's warm start and generator, the RNG, the counters and the curve are
    equal bit for bit, and so is the final planner's return."""
    train = recipe("gcl_ilqr")
    tiny = [a for a in TINY if not a.startswith("ilqr_samples_per_condition=")]  # a key is given once
    tiny += ["ilqr_samples_per_condition=1", "checkpoint_interval=400", "total_frames=1200"]  # 400 steps/it
    straight = train.main([*tiny, f"log_dir={tmp_path / 'a'}"])
    stopped = tmp_path / "b" / RUN

    def signal_after_first_checkpoint() -> None:
        deadline = time.monotonic() + 120
        while time.monotonic() < deadline and not list((stopped / "checkpoints").glob("checkpoint-*")):
            time.sleep(0.01)
        os.kill(os.getpid(), signal.SIGTERM)

    thread = threading.Thread(target=signal_after_first_checkpoint, daemon=True)
    thread.start()
    with pytest.raises(GracefulStop, match="stopped on SIGTERM at step .*resume=true"):
        train.main([*tiny, f"log_dir={tmp_path / 'b'}"])
    thread.join()
    resumed = train.main([*tiny, "resume=true", f"log_dir={tmp_path / 'b'}"])
    assert resumed["env_steps"] == straight["env_steps"] == 1200 and 0 < resumed["env_steps_this_session"] < 1200
    assert resumed["iterations"] == straight["iterations"] == 3 and resumed["sampling_policies"] == 3
    names = ("cost", "cost_optim", "controller_bank", "ilqr_sampler", "cost_generator", "demo_density", "rng")
    for name in names:
        assert_same(read_component(tmp_path / "a" / RUN, name), read_component(stopped, name), name)
    a, b = (
        {k: v for k, v in read_component(d, "loop").items() if k != "wall_time_s"}
        for d in (tmp_path / "a" / RUN, stopped)
    )
    assert_same(a, b, "loop")
    assert resumed["curve"] == straight["curve"]
    assert resumed["final_eval_returns"] == straight["final_eval_returns"]


@pytest.mark.slow
@pytest.mark.parametrize("seed", [0, 1, 2])
def test_gcl_ilqr_learns_pendulum(recipe, tmp_path, seed):
    """Pendulum-v1, recipes/gcl_ilqr (BC init, defaults), 40k env steps: the iLQR controller planned on the learned
    cost scores >= 0.8 and the learned cost's per-transition reward correlation (held-out expert + random
    episodes) is >= 0.7.

    Slow: 2-4 min a run on the shared 2-core machine, over the default suite's budget (a 12k-step run took 174 s
    there under load 10, so no fast variant fits in 60 s). Measured with exactly these settings
    (``benchmarks/gcl.py --compare-samplers``, raw JSON ``benchmarks/results/gcl_samplers_raw.json``): seed 0:
    score 0.950, correlation 0.900; seed 1: 1.003, 0.773; seed 2: not measured yet (the benchmark ran seeds 0-1).
    The BC policy alone scores as well on Pendulum (0.95 / 1.00): the score guards against regressions, the
    correlation is the cost-learning claim.
    """
    summary = recipe("gcl_ilqr").main([f"seed={seed}", "total_frames=40000", "progress=false", f"log_dir={tmp_path}"])
    assert summary["normalized_score"] >= 0.8, summary["curve"]
    assert summary["reward_correlation"]["all/pearson"] >= 0.7, summary["reward_correlation"]
