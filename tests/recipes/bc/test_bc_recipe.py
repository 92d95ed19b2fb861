from __future__ import annotations

import json

import pytest
import torch

from tests.recipes.conftest import read_scalars, tb_event_files
from torchrl_irl.data import available_experts

pytestmark = pytest.mark.skipif("Pendulum-v1" not in available_experts(), reason="Pendulum-v1 expert not shipped")

TINY = [
    "env=Pendulum-v1",
    "num_demos=3",
    "batch_size=64",
    "val_interval=50",
    "eval_interval=100",
    "eval_episodes=1",
    "final_eval_episodes=2",
    "hidden_sizes=[32,32]",
    "checkpoint_interval=100",
    "num_threads=1",
]


def _actor_params(run_dir):
    from torchrl.checkpoint import Checkpoint

    ckpts = sorted((run_dir / "checkpoints").iterdir())
    state = Checkpoint.read_component(ckpts[-1], "loss")
    return {k: v for k, v in state.items() if "actor_network_params" in k}


def test_bc_recipe_smoke_logs_checkpoints_and_summary(recipe, tmp_path):
    mod = recipe("bc")
    summary = mod.main([*TINY, "num_steps=200", f"log_dir={tmp_path}"])
    run_dir = tmp_path / "bc_Pendulum-v1_seed0"
    saved = json.loads((run_dir / "summary.json").read_text())
    for key in ("final_return_mean", "normalized_score", "steps", "wall_time_s", "env_steps"):
        assert key in saved
    assert saved["steps"] == 200 == summary["steps"]
    scalars = read_scalars(run_dir)
    assert {"train/loss_bc", "validation/loss_bc", "eval/return", "eval/normalized_score"} <= set(scalars)
    assert tb_event_files(run_dir)


def test_bc_resume_equals_uninterrupted(recipe, tmp_path):
    mod = recipe("bc")
    straight = mod.main([*TINY, "num_steps=200", f"log_dir={tmp_path / 'a'}"])
    mod.main([*TINY, "num_steps=100", f"log_dir={tmp_path / 'b'}"])
    resumed = mod.main([*TINY, "num_steps=200", "resume=true", f"log_dir={tmp_path / 'b'}"])
    assert resumed["steps"] == 200
    a = _actor_params(tmp_path / "a" / "bc_Pendulum-v1_seed0")
    b = _actor_params(tmp_path / "b" / "bc_Pendulum-v1_seed0")
    assert a.keys() == b.keys() and a
    for k in a:
        assert torch.equal(torch.as_tensor(a[k]), torch.as_tensor(b[k])), k
    assert straight["best_val_loss"] == pytest.approx(resumed["best_val_loss"])


def test_bc_recipe_rejects_unknown_override(recipe, tmp_path):
    mod = recipe("bc")
    with pytest.raises(ValueError, match="unknown config key.*num_demo"):
        mod.main(["num_demo=3", f"log_dir={tmp_path}"])


def test_a_batch_larger_than_the_demos_is_refused_under_its_own_key(recipe, tmp_path):
    from torchrl_irl.data.validate import DemoValidationError

    args = [a for a in TINY if not a.startswith(("num_demos=", "batch_size="))]
    with pytest.raises(DemoValidationError, match=r"^batch_size: 512 is larger .* Use batch_size<="):
        recipe("bc").main([*args, "num_demos=1", "batch_size=512", f"log_dir={tmp_path}"])
