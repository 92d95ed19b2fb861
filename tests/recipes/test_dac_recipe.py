"""recipes/dac: smoke run, bitwise resume (replay buffer included), NaN expert reward, learning on Pendulum-v1."""

from __future__ import annotations

import math

import pytest
from torchrl.checkpoint import Checkpoint

from tests.recipes._adversarial import assert_same, latest_checkpoint, poisoned_expert_root, read_component
from tests.recipes.conftest import read_scalars, tb_event_files

RUN = "dac_Pendulum-v1_seed0"
TINY = [
    "env=Pendulum-v1",
    "num_demos=2",
    "frames_per_batch=50",
    "init_random_frames=100",
    "hidden_sizes=[16,16]",
    "discriminator_hidden_sizes=[16]",
    "batch_size=32",
    "discriminator_batch_size=32",
    "buffer_size=400",
    "utd_ratio=0.5",
    "eval_interval=100",
    "eval_episodes=1",
    "final_eval_episodes=1",
    "checkpoint_interval=100",
    "progress=false",
]


def _replay(run_dir):
    """The run's checkpointed replay buffer, restored (integrity-checked) into a live TorchRL buffer."""
    from torchrl.data import LazyTensorStorage, TensorDictReplayBuffer

    from torchrl_irl.rewards.networks import LOGITS_KEY, make_discriminator
    from torchrl_irl.rewards.transform import LearnedReward
    from torchrl_irl.trainers.dac_data import DAC_OBS_KEY
    from torchrl_irl.trainers.rundir import VerifiedAdapter

    reward = LearnedReward(make_discriminator(4, 1, observation_key=DAC_OBS_KEY), form="f", in_key=LOGITS_KEY)
    buffer = TensorDictReplayBuffer(storage=LazyTensorStorage(400), transform=reward)
    path = next((latest_checkpoint(run_dir) / "components").glob("*-replay_buffer"))
    VerifiedAdapter.for_component(buffer).load(
        buffer, path, map_location=None, tensor_load_kwargs={}, args=(), kwargs={}
    )
    return buffer


def test_dac_resume_equals_uninterrupted(recipe, tmp_path):
    """100 frames + save + resume + 200 frames == 300 frames straight: networks, optimisers, replay, RNG, bitwise.

    Also the smoke run (TensorBoard events, summary) and the expert's env reward poisoned with NaN (never read).
    """
    mod = recipe("dac")
    args = [*TINY, f"demo_root={poisoned_expert_root(tmp_path)}"]
    straight = mod.main([*args, "total_frames=300", f"log_dir={tmp_path / 'straight'}"])
    mod.main([*args, "total_frames=100", f"log_dir={tmp_path / 'stopped'}"])
    resumed = mod.main([*args, "total_frames=300", "resume=true", f"log_dir={tmp_path / 'stopped'}"])
    assert straight["env_steps"] == resumed["env_steps"] == 300
    assert straight["sac_steps"] == resumed["sac_steps"] == 100  # (300 − 100 warm-up) · 0.5
    assert (
        math.isfinite(straight["final_eval_return"]) and straight["final_eval_return"] == resumed["final_eval_return"]
    )
    a, b = tmp_path / "straight" / RUN, tmp_path / "stopped" / RUN
    assert tb_event_files(a) and (a / "summary.json").exists()
    scalars = read_scalars(a)
    for tag in ("discriminator/loss_discriminator", "discriminator/loss_gradient_penalty", "sac/loss_qvalue"):
        assert scalars[tag] and all(math.isfinite(v) for _, v in scalars[tag]), tag
    names = Checkpoint.manifest(latest_checkpoint(a))["components"].keys()
    assert {"sac_loss", "sac_optim", "discriminator", "replay_buffer", "collector", "rng", "state"} <= set(names)
    for name in names:
        if name == "replay_buffer":  # dump/load: restore into live buffers (unused capacity is uninitialised memory)
            ra, rb = _replay(a), _replay(b)
            assert len(ra) == len(rb) == 300
            assert_same(ra.storage[:300].to_dict(), rb.storage[:300].to_dict(), name)
            assert_same(ra.state_dict()["_writer"], rb.state_dict()["_writer"], name)
            continue
        sa, sb = read_component(a, name), read_component(b, name)
        if name == "state":  # wall-clock time differs; the counters and evaluations must not
            sa.pop("wall_time_s"), sb.pop("wall_time_s")
        assert_same(sa, sb, name)


def test_dac_recipe_rejects_discrete_actions(recipe, tmp_path):
    with pytest.raises(ValueError, match="continuous actions"):
        recipe("dac").main(["env=CartPole-v1", "num_demos=2", f"log_dir={tmp_path}", "progress=false"])


@pytest.mark.parametrize("seed", [0, pytest.param(1, marks=pytest.mark.slow), pytest.param(2, marks=pytest.mark.slow)])
def test_dac_learns_pendulum_quickly(recipe, tmp_path, seed):
    """Fast learning check: 4 demos, 3000 env steps (500 random, then 2500 SAC steps) reach >= 0.3 expert-normalised.

    Final scores (5 episodes) with these exact settings, seeds 0 / 1 / 2: 0.754 / 0.989 / 0.379 (random: 0, the
    shipped expert: 1), each ~42-47 s of CPU (4.5-5 min wall on the shared 2-core machine at load 10). Seed 0 runs
    in the default suite, seeds 1 and 2 with ``-m slow``. (A longer run, lr 3e-4, seed 0: 0.91 at 5000 env steps.)
    """
    summary = recipe("dac").main(
        [
            "env=Pendulum-v1",
            f"seed={seed}",
            "num_demos=4",
            "total_frames=3000",
            "init_random_frames=500",
            "hidden_sizes=[64,64]",
            "batch_size=128",
            "discriminator_batch_size=128",
            "lr=1e-3",
            "buffer_size=3000",
            "eval_interval=100000",
            "final_eval_episodes=5",
            "checkpoint_interval=100000",
            "progress=false",
            f"log_dir={tmp_path}",
        ]
    )
    assert summary["normalized_score"] >= 0.3, summary["normalized_score"]
