from __future__ import annotations

import json

import pytest
import torch

from tests.recipes.conftest import read_scalars, tb_event_files
from torchrl_irl.data import available_experts

pytestmark = pytest.mark.skipif(
    not {"Pendulum-v1", "CartPole-v1"} <= set(available_experts()),
    reason="Pendulum-v1 / CartPole-v1 experts not shipped",
)

TINY = [
    "num_demos=2",
    "batch_size=32",
    "log_interval=20",
    "eval_interval=40",
    "eval_episodes=1",
    "final_eval_episodes=1",
    "hidden_sizes=[16,16]",
    "checkpoint_interval=40",
    "progress=false",
]


def _params(run_dir, part="loss"):
    from torchrl.checkpoint import Checkpoint

    ckpts = sorted(p for p in (run_dir / "checkpoints").iterdir() if p.name.startswith("checkpoint-"))
    return Checkpoint.read_component(ckpts[-1], part)


def test_offline_recipe_smoke_logs_checkpoints_and_summary(recipe, tmp_path):
    summary = recipe("iq_learn").main(["env=CartPole-v1", *TINY, "num_steps=80", f"log_dir={tmp_path}"])
    run_dir = tmp_path / "iq_learn_CartPole-v1_seed0"
    saved = json.loads((run_dir / "summary.json").read_text())
    for key in ("final_return_mean", "normalized_score", "steps", "gradient_steps", "env_steps", "wall_time_s"):
        assert key in saved, key
    assert saved["steps"] == 80 == summary["steps"] and saved["env_steps"] == 0 and saved["online"] is False
    assert [row[0] for row in saved["eval_curve"]] == [40, 80]
    scalars = read_scalars(run_dir)
    assert {"train/loss_softq", "train/loss_value", "train/loss_chi2", "eval/return", "final/return"} <= set(scalars)
    assert tb_event_files(run_dir)
    # the recovered reward r_Q = Q(s, a) - γ(1 - terminated)·V(s'), exported and loaded back as a transform
    from torchrl_irl.rewards import LearnedReward

    assert saved["reward_dir"] == str(run_dir / "reward")
    reward = LearnedReward.from_run(run_dir)
    assert "IQ-Learn" in reward.description


def test_bc_term_logs_on_continuous_actions_and_is_refused_for_discrete(recipe, tmp_path):
    """``bc_coef`` reaches the continuous actor's loss (``train/loss_bc`` logged); CartPole's soft-Q policy has no
    actor to clone into, and the run is refused naming the key rather than the term silently dropped."""
    recipe("iq_learn").main(["env=Pendulum-v1", *TINY, "num_steps=40", "bc_coef=1.0", f"log_dir={tmp_path}"])
    scalars = read_scalars(tmp_path / "iq_learn_Pendulum-v1_seed0")
    assert {"train/loss_bc", "train/expert_log_prob", "train/clamped_fraction", "train/loss_actor"} <= set(scalars)
    with pytest.raises(ValueError, match="bc_coef"):
        recipe("iq_learn").main(["env=CartPole-v1", *TINY, "num_steps=40", "bc_coef=1.0", f"log_dir={tmp_path}/d"])


def test_offline_resume_equals_uninterrupted(recipe, tmp_path):
    """Pendulum (actor, critic and target network): 40 steps + resume + 40 steps == 80 steps, bit for bit."""
    mod = recipe("iq_learn")
    args = ["env=Pendulum-v1", *TINY]
    straight = mod.main([*args, "num_steps=80", f"log_dir={tmp_path / 'a'}"])
    mod.main([*args, "num_steps=40", f"log_dir={tmp_path / 'b'}"])
    resumed = mod.main([*args, "num_steps=80", "resume=true", f"log_dir={tmp_path / 'b'}"])
    assert resumed["steps"] == 80 == straight["steps"]
    a = _params(tmp_path / "a" / "iq_learn_Pendulum-v1_seed0")
    b = _params(tmp_path / "b" / "iq_learn_Pendulum-v1_seed0")
    assert a.keys() == b.keys() and any("target_qvalue" in k for k in a) and any("actor_network" in k for k in a)
    for k in a:
        assert torch.equal(torch.as_tensor(a[k]), torch.as_tensor(b[k])), k
    assert resumed["final_return_mean"] == straight["final_return_mean"]


@pytest.mark.parametrize("env", ["CartPole-v1", "Pendulum-v1"])
def test_online_recipe_collects_learns_and_resumes(recipe, tmp_path, env):
    mod = recipe("iq_learn")
    args = [
        f"env={env}",
        *TINY,
        "online=true",
        "value_loss=value",
        "regularizer=all",
        "frames_per_batch=20",
        "init_random_frames=40",
        "utd_ratio=0.5",
        "buffer_size=1000",
    ]
    first = mod.main([*args, "num_steps=80", f"log_dir={tmp_path}"])
    assert first["online"] is True and first["env_steps"] == 80
    assert first["gradient_steps"] == 3 * 10  # batches 2, 3, 4 (frames 40, 60, 80) each take 20 * 0.5 steps
    last = sorted((tmp_path / f"iq_learn_{env}_seed0" / "checkpoints").glob("checkpoint-*"))[-1]
    (replay_dir,) = (last / "components").glob("*-replay")  # the library's replay adapter: filled rows, JSON state
    assert json.loads((replay_dir / "replay.json").read_text())["len"] == 80
    rows = {p.relative_to(replay_dir / "rows").as_posix() for p in (replay_dir / "rows").rglob("*.memmap")}
    assert "next/observation.memmap" in rows and not any("reward" in r for r in rows)  # no env reward stored
    resumed = mod.main([*args, "num_steps=120", "resume=true", f"log_dir={tmp_path}"])
    assert resumed["env_steps"] == 120 and resumed["gradient_steps"] == 50
    scalars = read_scalars(tmp_path / f"iq_learn_{env}_seed0")
    assert {"train/agent_reward", "train/expert_reward", "eval/return"} <= set(scalars)


def test_a_batch_larger_than_the_demos_is_refused_under_its_own_key(recipe, tmp_path):
    from torchrl_irl.data.validate import DemoValidationError

    args = ["env=CartPole-v1", *(a for a in TINY if not a.startswith("batch_size=")), "batch_size=1500"]
    with pytest.raises(DemoValidationError, match=r"^batch_size: 1500 is larger .* Use batch_size<=1000"):
        recipe("iq_learn").main([*args, "num_steps=10", f"log_dir={tmp_path}"])
