"""recipes/dagger: smoke run with tiny overrides, seeded runs identical, resume equals an uninterrupted run."""

from __future__ import annotations

import json

import pytest
import torch

from tests.recipes.conftest import load_recipe, read_scalars, tb_event_files
from torchrl_irl.data import available_experts

TINY = [
    "env=PointMassNav-v0",
    "num_demos=3",
    "num_envs=4",
    "frames_per_round=80",
    "num_steps_initial=60",
    "num_steps_per_round=40",
    "batch_size=64",
    "hidden_sizes=[32,32]",
    "head_sizes=[16]",
    "eval_episodes=8",
    "final_eval_episodes=8",
    "num_threads=1",
]
RUN = "dagger_PointMassNav-v0_seed{}"


@pytest.fixture(autouse=True)
def _one_thread():
    n = torch.get_num_threads()
    yield
    torch.set_num_threads(n)  # the recipe sets num_threads=1; give the rest of the suite its setting back


def _last_checkpoint(run_dir):
    return sorted((run_dir / "checkpoints").iterdir())[-1]


def _params(run_dir) -> dict[str, torch.Tensor]:
    from torchrl.checkpoint import Checkpoint

    state = Checkpoint.read_component(_last_checkpoint(run_dir), "loss")
    return {k: torch.as_tensor(v) for k, v in state.items() if "actor_network_params" in k}


def _assert_same(a: dict, b: dict) -> None:
    assert a.keys() == b.keys() and a
    for k in a:
        assert torch.equal(a[k], b[k]), k


def test_dagger_recipe_smoke_logs_rounds_checkpoints_policies(tmp_path):
    summary = load_recipe("dagger").main([*TINY, "num_rounds=2", f"log_dir={tmp_path}"])
    run_dir = tmp_path / RUN.format(0)
    saved = json.loads((run_dir / "summary.json").read_text())
    assert saved["normalized_score"] == pytest.approx(summary["normalized_score"])
    for key in (
        "final_return_mean",
        "normalized_score",
        "bc_normalized_score",
        "best_round",
        "labelled_steps",
        "expert_calls",
        "env_steps",
        "history",
        "success_per_command",
        "wall_time_s",
    ):
        assert key in saved, key
    assert saved["expert_calls"] == 2  # one expert call per round (one collector batch each)
    assert saved["labelled_steps"] == saved["demo_transitions"] + 2 * 80
    assert saved["dataset_rounds"] == {"0": saved["demo_transitions"], "1": 80, "2": 80}
    assert [h["round"] for h in saved["history"]] == [0, 1, 2]
    scalars = read_scalars(run_dir)
    per_round = {
        "dagger/return",
        "dagger/normalized_score",
        "dagger/dataset_size",
        "dagger/agreement",
        "dagger/agreement_collected",
        "dagger/beta",
        "dagger/labelled_steps",
        "train/loss_bc",
    }
    assert per_round <= set(scalars), sorted(scalars)
    assert [step for step, _ in sorted(scalars["dagger/dataset_size"])] == [0, 1, 2]
    assert "by_labelled_steps/normalized_score" in scalars and "final/normalized_score" in scalars
    assert tb_event_files(run_dir) and any((run_dir / "checkpoints").iterdir())
    assert sorted(p.name for p in (run_dir / "policies").iterdir()) == ["round_000.pt", "round_001.pt", "round_002.pt"]
    weights = torch.load(run_dir / "policies" / "round_001.pt", weights_only=True)
    assert weights and all(isinstance(v, torch.Tensor) for v in weights.values())


def test_dagger_recipe_seeded_runs_identical(tmp_path):
    mod = load_recipe("dagger")
    a = mod.main([*TINY, "num_rounds=1", f"log_dir={tmp_path / 'a'}"])
    b = mod.main([*TINY, "num_rounds=1", f"log_dir={tmp_path / 'b'}"])
    mod.main([*TINY, "num_rounds=1", "seed=1", f"log_dir={tmp_path / 'c'}"])
    assert a["history"] == b["history"] and a["final_return_mean"] == b["final_return_mean"]
    _assert_same(_params(tmp_path / "a" / RUN.format(0)), _params(tmp_path / "b" / RUN.format(0)))
    pa, pc = _params(tmp_path / "a" / RUN.format(0)), _params(tmp_path / "c" / RUN.format(1))
    assert any(not torch.equal(pa[k], pc[k]) for k in pa)


def test_dagger_resume_equals_uninterrupted(tmp_path):
    mod = load_recipe("dagger")
    straight = mod.main([*TINY, "num_rounds=2", f"log_dir={tmp_path / 'a'}"])
    mod.main([*TINY, "num_rounds=1", f"log_dir={tmp_path / 'b'}"])
    resumed = mod.main([*TINY, "num_rounds=2", "resume=true", f"log_dir={tmp_path / 'b'}"])
    assert resumed["history"] == straight["history"]
    assert resumed["expert_calls"] == straight["expert_calls"] == 2  # counters restored, not restarted
    assert resumed["dataset_rounds"] == straight["dataset_rounds"]
    _assert_same(_params(tmp_path / "a" / RUN.format(0)), _params(tmp_path / "b" / RUN.format(0)))


def test_dagger_recipe_linear_schedule_cold_start_agreement_selection(tmp_path):
    summary = load_recipe("dagger").main(
        [
            *TINY,
            "num_rounds=3",
            "beta_schedule=linear",
            "beta_start=0.8",
            "beta_end=0.2",
            "warm_start=false",
            "selection=agreement",
            f"log_dir={tmp_path}",
        ]
    )
    history = summary["history"]
    assert [h["beta"] for h in history] == pytest.approx([1.0, 0.8, 0.5, 0.2])  # round 0: the expert's demos
    agreements = [h["agreement"] for h in history]
    assert summary["best_round"] == max(range(len(agreements)), key=lambda i: (agreements[i], i))  # ties: later


@pytest.mark.skipif("Pendulum-v1" not in available_experts(), reason="Pendulum-v1 expert not shipped")
def test_dagger_recipe_smoke_on_a_shipped_expert(tmp_path):
    summary = load_recipe("dagger").main(
        [
            "env=Pendulum-v1",
            "num_demos=1",
            "num_rounds=1",
            "frames_per_round=100",
            "num_steps_initial=40",
            "num_steps_per_round=40",
            "batch_size=64",
            "hidden_sizes=[32,32]",
            "eval_episodes=1",
            "final_eval_episodes=1",
            "eval_bc_baseline=false",
            "num_threads=1",
            f"log_dir={tmp_path}",
        ]
    )
    assert summary["labelled_steps"] == 200 + 100 and summary["expert_calls"] == 1
    assert {"dagger/return", "dagger/agreement"} <= set(read_scalars(tmp_path / "dagger_Pendulum-v1_seed0"))


@pytest.mark.parametrize(
    ("override", "match"),
    [
        (["num_demo=3"], "unknown config key"),
        (["total_frames=100", "frames_per_round=30"], "not a multiple of frames_per_round"),
        (["env=Pendulum-v1", "num_envs=4"], r"dagger steps several envs .* on PointMassNav-v0 only.*Fix: num_envs=1"),
        (["beta_schedule=constant"], "needs beta"),
        (["beta_schedule=exponential", "beta_p=0.5", "beta=0.2"], "does not read"),
        (["selection=loss"], "selection: expected"),
    ],
)
def test_dagger_recipe_rejects_bad_config(tmp_path, override, match):
    given = {o.split("=")[0] for o in override}  # a key is given once: the override replaces TINY's
    base = [a for a in TINY if a.split("=")[0] not in given]
    with pytest.raises(ValueError, match=match):
        load_recipe("dagger").main([*base, *override, f"log_dir={tmp_path}"])
