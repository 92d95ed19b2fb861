"""recipes/conditional: the branched policy follows each command; an unconditioned one cannot.

Stated margins (seed 0, 60 scripted demos, 1200 BC steps on the action MSE, 100 fresh episodes per command): the branched
policy reaches the commanded goal in >= 90% of episodes for *every* command; the unconditioned policy
(observation only) succeeds in <= 50% on average and <= 30% for its worst command (it can at best pick one
goal, or drive between them). Measured while writing the test: branched 1.0 / 1.0 / 1.0 (seeds 0, 1, 2);
unconditioned 0.0 / 0.41 / 0.07 (seed 0).
"""

from __future__ import annotations

import json

import pytest
import torch

from tests.recipes.conftest import load_recipe, read_scalars

LEARN = [
    "num_demos=60",
    "num_steps=1200",
    "val_interval=300",
    "eval_interval=1200",
    "eval_episodes=10",
    "final_eval_episodes=100",
    "num_threads=1",
]
TINY = [
    "num_demos=6",
    "num_steps=60",
    "batch_size=32",
    "val_interval=20",
    "eval_interval=40",
    "eval_episodes=4",
    "final_eval_episodes=4",
    "checkpoint_interval=20",
    "hidden_sizes=[16,16]",
    "head_sizes=[8]",
    "num_threads=1",
]


@pytest.fixture(autouse=True)
def _restore_threads():
    n = torch.get_num_threads()
    yield
    torch.set_num_threads(n)


def test_branched_policy_follows_each_command_unconditioned_cannot(tmp_path):
    mod = load_recipe("conditional")
    branched = mod.main([*LEARN, "policy=branched", f"log_dir={tmp_path}"])
    uncond = mod.main([*LEARN, "policy=unconditioned", f"log_dir={tmp_path}"])
    rates_b, rates_u = branched["success_per_command"], uncond["success_per_command"]
    assert set(rates_b) == {"A", "B", "C"}
    assert min(rates_b.values()) >= 0.9, rates_b
    assert sum(rates_u.values()) / 3 <= 0.5 and min(rates_u.values()) <= 0.3, rates_u
    scalars = read_scalars(tmp_path / "conditional_branched_PointMassNav-v0_seed0")
    assert {"eval/success_A", "eval/success_B", "eval/success_C", "final/success_mean", "train/loss_bc"} <= set(scalars)


def test_conditional_recipe_resume_equals_uninterrupted(tmp_path):
    from torchrl.checkpoint import Checkpoint

    mod = load_recipe("conditional")
    mod.main([*TINY, "policy=command_input", f"log_dir={tmp_path / 'a'}"])
    mod.main([*TINY[:1], "num_steps=40", *TINY[2:], "policy=command_input", f"log_dir={tmp_path / 'b'}"])
    resumed = mod.main([*TINY, "policy=command_input", "resume=true", f"log_dir={tmp_path / 'b'}"])
    assert resumed["steps"] == 60
    run = "conditional_command_input_PointMassNav-v0_seed0"
    saved = json.loads((tmp_path / "b" / run / "summary.json").read_text())
    assert saved["success_per_command"] == resumed["success_per_command"]
    a, b = (
        Checkpoint.read_component(sorted((tmp_path / d / run / "checkpoints").iterdir())[-1], "loss")
        for d in ("a", "b")
    )
    assert a.keys() == b.keys()
    for k in a:
        assert torch.equal(torch.as_tensor(a[k]), torch.as_tensor(b[k])), k


def test_conditional_recipe_rejects_other_envs(tmp_path):
    with pytest.raises(
        ValueError,
        match=r"env=Pendulum-v1: conditional imitates .* PointMassNav-v0.*Fix: use recipes/bc or recipes/dagger",
    ):
        load_recipe("conditional").main(["env=Pendulum-v1", f"log_dir={tmp_path}"])
