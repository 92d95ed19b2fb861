from __future__ import annotations

import json

import pytest
import torch

from tests.recipes.conftest import read_scalars, tb_event_files

TINY = [
    "num_conditions=3",
    "first_ilqr_iterations=5",
    "ilqr_iterations=2",
    "policy_epochs=2",
    "hidden_sizes=[16,16]",
    "eval_episodes=2",
    "eval_ilqr_iterations=5",
    "progress=false",
]


def _params(run_dir):
    from torchrl.checkpoint import Checkpoint

    ckpts = sorted((run_dir / "checkpoints").iterdir())
    return Checkpoint.read_component(ckpts[-1], "loss"), Checkpoint.read_component(ckpts[-1], "gps")


def test_gps_recipe_smoke_logs_diagnostics_checkpoints_and_summary(recipe, tmp_path):
    summary = recipe("gps").main([*TINY, "num_iterations=2", f"log_dir={tmp_path}"])
    run_dir = tmp_path / "gps_Pendulum-v1_seed0"
    saved = json.loads((run_dir / "summary.json").read_text())
    for key in ("final_return_mean", "ilqr_return_mean", "random_return_mean", "fraction_of_ilqr", "env_steps"):
        assert key in saved
    assert saved["iterations"] == 2 == summary["iterations"] and len(saved["history"]) == 2
    scalars = read_scalars(run_dir)
    for name in (
        "cost",
        "constraint_violation_mean",
        "constraint_violation_max",
        "dual_norm",
        "ilqr_iterations",
        "ilqr_step_size_mean",
    ):
        assert len(scalars[f"train/{name}"]) == 2, name
    assert tb_event_files(run_dir)


def test_gps_resume_equals_uninterrupted(recipe, tmp_path):
    mod = recipe("gps")
    straight = mod.main([*TINY, "num_iterations=2", f"log_dir={tmp_path / 'a'}"])
    mod.main([*TINY, "num_iterations=1", f"log_dir={tmp_path / 'b'}"])
    resumed = mod.main([*TINY, "num_iterations=2", "resume=true", f"log_dir={tmp_path / 'b'}"])
    assert resumed["iterations"] == 2
    (la, ga), (lb, gb) = (_params(tmp_path / d / "gps_Pendulum-v1_seed0") for d in ("a", "b"))
    assert la.keys() == lb.keys() and la
    for k in la:
        assert torch.equal(torch.as_tensor(la[k]), torch.as_tensor(lb[k])), k
    for k in ("multipliers", "U", "K"):
        assert torch.equal(ga[k], gb[k]), k
    assert straight["final_return_mean"] == pytest.approx(resumed["final_return_mean"])


def test_gps_recipe_rejects_bad_overrides(recipe, tmp_path):
    with pytest.raises(ValueError, match="unknown config key.*num_condition"):
        recipe("gps").main(["num_condition=3", f"log_dir={tmp_path}"])
    with pytest.raises(ValueError, match=r"env=HalfCheetah-v5: gps optimises trajectories .*Fix: use recipes/expert"):
        recipe("gps").main(["env=HalfCheetah-v5", f"log_dir={tmp_path}"])


def test_gps_budget_is_num_iterations_at_least_one(recipe, tmp_path):
    """The global rename (iterations -> num_iterations) and no untrained run: iterations=0 used to report the
    initial policy as the result."""
    from torchrl_irl.config import ConfigError

    with pytest.raises(ConfigError, match="num_iterations"):
        recipe("gps").main(["iterations=2", f"log_dir={tmp_path}"])
    with pytest.raises(ConfigError, match=r"num_iterations: expected int, in \[1, inf\)"):
        recipe("gps").main(["num_iterations=0", f"log_dir={tmp_path}"])
    assert not any(tmp_path.iterdir())


def test_gps_evaluates_the_policy_on_multiples_of_eval_interval(recipe, tmp_path):
    """eval_interval=2 over 3 iterations: one evaluation, after iteration 2, in that iteration's diagnostics;
    eval_interval=0: none during training (the final evaluation is the recipe's)."""
    summary = recipe("gps").main([*TINY, "num_iterations=3", "eval_interval=2", f"log_dir={tmp_path / 'a'}"])
    assert ["eval_return" in h for h in summary["history"]] == [False, True, False]
    scalars = read_scalars(tmp_path / "a" / "gps_Pendulum-v1_seed0")
    assert [step for step, _ in scalars["eval/return"]] == [2]
    summary = recipe("gps").main([*TINY, "num_iterations=1", "eval_interval=0", f"log_dir={tmp_path / 'b'}"])
    assert not any("eval_return" in h for h in summary["history"]) and summary["iterations"] == 1
