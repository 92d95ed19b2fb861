"""benchmarks/reward_transfer.py's commands, dry (recipes and evaluations replaced): Pendulum-v1 keeps the recipe
defaults, HalfCheetah-v5 gets the adversarial benchmark's overrides, and the run order puts the transfer cells first."""

from __future__ import annotations

import importlib.util
import sys
from pathlib import Path
from types import SimpleNamespace

import pytest

ROOT = Path(__file__).resolve().parents[1]


def _dry_run(monkeypatch, tmp_path, *argv: str) -> list[list[str]]:
    monkeypatch.syspath_prepend(str(ROOT / "benchmarks"))
    spec = importlib.util.spec_from_file_location(
        "benchmarks_reward_transfer_dry", ROOT / "benchmarks" / "reward_transfer.py"
    )
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    calls: list[list[str]] = []

    class Recipe:
        def __init__(self, name: str) -> None:
            self.name = name

        def main(self, overrides: list[str]) -> dict:
            calls.append([self.name, *overrides])
            return {"final_eval_return": float(len(calls))}

    monkeypatch.setattr(module, "load_recipe", Recipe)
    monkeypatch.setattr(module, "evaluate", lambda *a, **k: SimpleNamespace(mean_return=0.0))
    monkeypatch.setattr(module, "write_result", lambda *a, **k: None)
    monkeypatch.setattr(module, "load_expert", lambda *a, **k: None)
    monkeypatch.setattr(sys, "argv", ["reward_transfer.py", *argv, "--root", str(tmp_path)])
    module.main()
    return calls


def test_pendulum_commands_keep_the_recipe_defaults(monkeypatch, tmp_path):
    calls = _dry_run(monkeypatch, tmp_path, "--sources", "AIRL g(s)", "GAIL")
    assert calls[0][:2] == ["trpo", "env=Pendulum-v1"] and "max_kl=0.02" in calls[0] and "dynamics=m=1.5" in calls[0]
    assert calls[1][:4] == ["airl", "env=Pendulum-v1", "seed=0", "state_only=true"] and calls[1][4] == "progress=false"
    fresh = [c for c in calls if c[0] == "reward_transfer"]
    assert len(fresh) == 6  # AIRL g(s) at alpha 0 and 0.3, GAIL at 0.3, on two settings
    assert {next(o for o in c if o.startswith("entropy_alpha=")) for c in fresh} == {
        "entropy_alpha=0.0",
        "entropy_alpha=0.3",
    }
    assert not any(o.startswith(("gamma=", "max_kl=")) for c in fresh for o in c)  # the recipe's Pendulum settings


def test_halfcheetah_commands_and_order(monkeypatch, tmp_path):
    args = ["--env", "HalfCheetah-v5", "--dynamics", "gear:bthigh=0", "--retrain-frames", "1000000"]
    calls = _dry_run(monkeypatch, tmp_path, *args, "--sources", "AIRL g(s)", "GAIL")
    names = [
        (c[0], next(o for o in c if o.startswith("dynamics=")) if c[0] != "airl" and c[0] != "gail" else "")
        for c in calls
    ]
    assert names == [
        ("trpo", "dynamics=gear:bthigh=0"),  # the true-reward reference first
        ("airl", ""),
        ("reward_transfer", "dynamics=gear:bthigh=0"),
        ("gail", ""),
        ("reward_transfer", "dynamics=gear:bthigh=0"),
        ("reward_transfer", "dynamics="),  # the re-use column last
        ("reward_transfer", "dynamics="),
    ]
    for source in (calls[1], calls[3]):
        for override in ("policy_optimizer=trpo", "num_demos=25", "total_frames=1000000", "gamma=0.99", "max_kl=0.01"):
            assert override in source, (override, source)
        assert "discriminator_batch_size=1024" in source
    for policy in (calls[0], *calls[4:]):
        for override in ("gamma=0.99", "gae_lambda=0.95", "max_kl=0.01", "total_frames=1000000"):
            assert override in policy, (override, policy)
    assert all("entropy_alpha=0.05" in c for c in calls if c[0] == "reward_transfer")  # no plain-RL contrast row


def test_true_same_env_adds_one_reference(monkeypatch, tmp_path):
    args = ["--env", "HalfCheetah-v5", "--dynamics", "gear:bthigh=0", "--sources", "GAIL", "--true-same-env"]
    calls = _dry_run(monkeypatch, tmp_path, *args)
    assert [c[0] for c in calls[:2]] == ["trpo", "trpo"] and "dynamics=" in calls[0] and "dynamics=" not in calls[1]


def test_an_env_without_settings_is_refused(monkeypatch, tmp_path):
    with pytest.raises(SystemExit):
        _dry_run(monkeypatch, tmp_path, "--env", "Hopper-v5")


def test_iq_learn_source_runs_its_own_one_demo_settings(monkeypatch, tmp_path):
    args = ["--env", "HalfCheetah-v5", "--dynamics", "gear:bthigh=0", "--sources", "IQ-Learn r_Q"]
    calls = _dry_run(monkeypatch, tmp_path, *args)
    source = next(c for c in calls if c[0] == "iq_learn")
    for override in ("online=true", "num_demos=1", "value_loss=value", "num_steps=500000", "seed=0"):
        assert override in source, (override, source)
    assert not any(o.startswith(("policy_optimizer=", "discriminator_batch_size=")) for o in source)  # not GAIL's
    assert sum(o.startswith("env=") for o in source) == 1
    fresh = [c for c in calls if c[0] == "reward_transfer"]
    assert len(fresh) == 2 and all("reward_form=f" in c for c in fresh)


def test_source_run_reuses_a_finished_run_of_the_same_recipe_env_and_seed(monkeypatch, tmp_path):
    import json

    run = tmp_path / "iq_run"
    run.mkdir()
    (run / "summary.json").write_text(
        json.dumps({"algo": "iq_learn", "env": "HalfCheetah-v5", "seed": 0, "final_return_mean": 4000.0})
    )
    args = ["--env", "HalfCheetah-v5", "--dynamics", "gear:bthigh=0", "--sources", "IQ-Learn r_Q"]
    calls = _dry_run(monkeypatch, tmp_path, *args, "--source-run", f"IQ-Learn r_Q={run}")
    assert [c[0] for c in calls] == ["trpo", "reward_transfer", "reward_transfer"]  # nothing retrained
    assert all(f"reward_from={run}" in c for c in calls[1:])
    # another seed is trained: the given run is seed 0's
    calls = _dry_run(monkeypatch, tmp_path / "s1", *args, "--seeds", "1", "--source-run", f"IQ-Learn r_Q={run}")
    assert "iq_learn" in [c[0] for c in calls]
    (run / "summary.json").write_text(json.dumps({"algo": "airl", "env": "HalfCheetah-v5", "seed": 0}))
    with pytest.raises(SystemExit, match="is a airl run on HalfCheetah-v5, expected iq_learn"):
        _dry_run(monkeypatch, tmp_path / "bad", *args, "--source-run", f"IQ-Learn r_Q={run}")
    with pytest.raises(SystemExit, match="expected NAME=<run dir>"):
        _dry_run(monkeypatch, tmp_path / "bad2", *args, "--source-run", f"IQ={run}")
    with pytest.raises(SystemExit, match="summary.json not found"):
        _dry_run(monkeypatch, tmp_path / "bad3", *args, "--source-run", f"IQ-Learn r_Q={tmp_path / 'none'}")
