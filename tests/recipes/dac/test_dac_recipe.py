"""recipes/dac: smoke run, bitwise resume (replay buffer included), NaN expert reward, learning on Pendulum-v1 --
with GAIL's and AIRL's discriminators -- and the learned reward exported, reloaded exactly and retrained on."""

from __future__ import annotations

import math

import pytest
import torch
from torchrl.checkpoint import Checkpoint

from tests.recipes._adversarial import (
    assert_reward_export,
    assert_same,
    latest_checkpoint,
    poisoned_expert_root,
    read_component,
)
from tests.recipes.conftest import TINY_DAC, load_recipe, read_scalars, tb_event_files

RUN = "dac_Pendulum-v1_seed0"
TINY = ["env=Pendulum-v1", *TINY_DAC]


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


def _assert_from_run_prices_like_training(run_dir, *, airl: bool) -> None:
    """``LearnedReward.from_run`` on RAW demo transitions (some marked terminated) == the run's final discriminator
    pricing the replay rows ``dac_transitions`` makes of them (normalised, absorbing indicator), bitwise."""
    from torchrl_irl.data import load_demo_source
    from torchrl_irl.envs import ObsNormStats
    from torchrl_irl.rewards.artefact import build_reward_network, read_reward
    from torchrl_irl.rewards.networks import LOGITS_KEY
    from torchrl_irl.rewards.transform import LearnedReward, learned_reward
    from torchrl_irl.trainers.dac_data import dac_transitions

    spec, _ = read_reward(run_dir)
    net = build_reward_network(spec["network"])  # the run's own network, from its checkpoint (not the artefact)
    net.load_state_dict(read_component(run_dir, "discriminator"))
    trained = LearnedReward(net, form="f", in_key="reward_f" if airl else LOGITS_KEY)
    obs_norm = ObsNormStats.from_state_dict(read_component(run_dir, "obs_norm"))
    demos, _ = load_demo_source("Pendulum-v1")
    raw = demos[:48].exclude(("next", "reward")).clone()
    raw["next", "terminated"][::7] = True  # priced as transitions into the absorbing state
    rows = dac_transitions(obs_norm.apply(raw.clone()), absorbing=True)[:48]
    expected = trained.compute_reward(rows)
    loaded = LearnedReward.from_run(run_dir)
    assert "observation" in loaded.in_keys and not any("observation_dac" in str(k) for k in loaded.in_keys)
    assert torch.equal(loaded.compute_reward(raw), expected)
    if airl:  # the transferable part: g(s) of the same network; form airl (f − log π) is refused for a DAC run
        g = LearnedReward.from_run(run_dir, form="g")
        torch.testing.assert_close(g.compute_reward(raw), net.g(rows.clone())["reward_g"], rtol=0, atol=0)
        with pytest.raises(ValueError, match="SAC on AIRL's f"):
            LearnedReward.from_run(run_dir, form="airl")
    else:
        gail = LearnedReward.from_run(run_dir, form="gail")  # another function of the same logit
        torch.testing.assert_close(gail.compute_reward(raw), learned_reward(expected, "gail"), rtol=0, atol=0)


@pytest.mark.parametrize("discriminator", ["gail", "airl"])
def test_dac_resume_equals_uninterrupted(recipe, tmp_path, discriminator):
    """100 frames + save + resume + 200 frames == 300 frames straight: networks, optimisers, replay, RNG, bitwise.

    Also the smoke run (TensorBoard events, summary), the expert's env reward poisoned with NaN (never read), and
    the exported reward (reloaded on raw keys, it reproduces the run's discriminator exactly).
    """
    mod = recipe("dac")
    args = [*TINY, f"discriminator={discriminator}", "state_only=true", f"demo_root={poisoned_expert_root(tmp_path)}"]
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
    assert_reward_export(a, 300, "discriminator")
    _assert_from_run_prices_like_training(a, airl=discriminator == "airl")


def _saved_steps(monkeypatch) -> list[int]:
    """The steps at which the run's checkpointer writes a checkpoint (scheduled or forced), in order."""
    from torchrl_irl.trainers import common

    steps: list[int] = []
    original = common._StoppableCheckpointer._save

    def record(self, step, *, force):
        path = original(self, step, force=force)
        if path is not None:
            steps.append(step)
        return path

    monkeypatch.setattr(common._StoppableCheckpointer, "_save", record)
    return steps


@pytest.mark.parametrize("stop_at", [150, 400], ids=["off-schedule", "last-step"])
def test_dac_sigterm_stop_keeps_the_checkpoint_schedule(recipe, tmp_path, monkeypatch, stop_at):
    """Issue 26 item 7: SIGTERM at an off-schedule step (150; checkpoints every 100) writes its stop checkpoint and
    moves no later one -- after the resume they fall at 200, 300, 400 as in the uninterrupted run -- and the final
    checkpoint and evaluation curve (integer steps) equal the uninterrupted run's. A stop at the last step, right
    after its evaluation, is not evaluated again on resume."""
    import os
    import signal

    from torchrl_irl.trainers import GracefulStop
    from torchrl_irl.trainers.dac import DACTrainer

    mod = recipe("dac")
    args = [*TINY, "total_frames=400"]
    saved = _saved_steps(monkeypatch)
    straight = mod.main([*args, f"log_dir={tmp_path / 'straight'}"])
    assert saved == [100, 200, 300, 400]
    saved.clear()
    end_step = DACTrainer.end_step

    def signalled(self, previous, metrics):
        if self.state.step == stop_at:
            os.kill(os.getpid(), signal.SIGTERM)  # handled at once, in this thread: stop at this step's checkpoint
        return end_step(self, previous, metrics)

    monkeypatch.setattr(DACTrainer, "end_step", signalled)
    with pytest.raises(GracefulStop, match=f"stopped on SIGTERM at step {stop_at}") as stop:
        mod.main([*args, f"log_dir={tmp_path / 'stopped'}"])
    assert stop.value.code == 0
    monkeypatch.setattr(DACTrainer, "end_step", end_step)
    resumed = mod.main([*args, "resume=true", f"log_dir={tmp_path / 'stopped'}"])
    expected = [100, 150, 200, 300, 400] if stop_at == 150 else [100, 200, 300, 400]
    assert saved == expected
    assert resumed["eval_curve"] == straight["eval_curve"] and [r[0] for r in straight["eval_curve"]] == [
        100,
        200,
        300,
        400,
    ]
    assert all(type(row[0]) is int for row in resumed["eval_curve"])
    assert resumed["final_eval_return"] == straight["final_eval_return"]
    a, b = tmp_path / "straight" / RUN, tmp_path / "stopped" / RUN
    for name in Checkpoint.manifest(latest_checkpoint(a))["components"]:
        if name == "replay_buffer":
            ra, rb = _replay(a), _replay(b)
            assert_same(ra.storage[:400].to_dict(), rb.storage[:400].to_dict(), name)
            continue
        sa, sb = read_component(a, name), read_component(b, name)
        if name == "state":
            sa.pop("wall_time_s"), sb.pop("wall_time_s")
        assert_same(sa, sb, name)


def test_dac_airl_refuses_gail_reward_forms(recipe, tmp_path):
    """With AIRL's discriminator SAC's reward is f: a GAIL reward_form is refused, not silently ignored."""
    with pytest.raises(ValueError, match="reward_form='gail'.*SAC's reward is AIRL's f"):
        recipe("dac").main([*TINY, "discriminator=airl", "reward_form=gail", f"log_dir={tmp_path}"])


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


def test_dac_learns_to_balance_where_episodes_terminate(recipe, tmp_path):
    """InvertedPendulum-v5 terminates when the pole falls: the absorbing state must be priced as the agent's, not
    the expert's (the expert of the 4 demos never falls), or SAC learns to fall at once.

    Seed 0, these settings run to 8000 env steps and evaluated every 1000. With the absorbing state out of the
    gradient penalty (``GAILDiscriminatorLoss(penalty_skip_key=..., penalty_indicator_key=...)``): returns
    30, 2, 61, 1000, 174, 162, 55, final 1000, and 544 terminations in all (526 by 4000 steps, about 100 of them
    in the 500 random warm-up steps). With it in (the penalty's slope tied ``s_a`` to the expert's states): 2 at
    every evaluation, 2464 terminations (the pole dropped every ~3 steps).

    The check stops at 4000 env steps (about 40 s of CPU), where the score sits on a steep, seed-dependent part of
    the curve: 0.21 (526 terminations) with the SAC step before its grouped-critic backward; 0.09 with it (seed 0,
    and 1.0 at 8000 steps), 0.05 with seed 1 (507 terminations). The unfixed recipe scores -0.003 and falls about
    1100 times by 4000 steps (805 by 3000, 2464 by 8000), so the termination count is the robust part of this
    check and the score only has to be clear of the unfixed recipe's.
    """
    summary = recipe("dac").main(
        [
            "env=InvertedPendulum-v5",
            "num_demos=4",
            "total_frames=4000",
            "init_random_frames=500",
            "hidden_sizes=[64,64]",
            "batch_size=128",
            "discriminator_batch_size=128",
            "lr=1e-3",
            "buffer_size=4000",
            "eval_interval=100000",
            "final_eval_episodes=5",
            "checkpoint_interval=100000",
            "progress=false",
            f"log_dir={tmp_path}",
        ]
    )
    assert summary["saw_termination"] and 0 < summary["absorbing_entries"] <= 700, summary["absorbing_entries"]
    assert summary["normalized_score"] >= 0.03, summary["normalized_score"]


@pytest.mark.parametrize("seed", [0, pytest.param(1, marks=pytest.mark.slow), pytest.param(2, marks=pytest.mark.slow)])
def test_dac_airl_learns_pendulum_quickly(recipe, tmp_path, seed):
    """discriminator=airl state_only=true, the settings of test_dac_learns_pendulum_quickly: >= 0.3 expert-normalised.

    Final scores (5 episodes) with these exact settings, seeds 0 / 1 / 2: 0.992 / 0.995 / 0.653, each 39-49 s of
    CPU (2-3.3 min wall on the shared 2-core machine at load 5-7). Seed 0 runs in the default suite, seeds 1 and 2
    with ``-m slow``.
    """
    summary = recipe("dac").main(
        [
            "env=Pendulum-v1",
            "discriminator=airl",
            "state_only=true",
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
    assert summary["discriminator"] == "airl"
    assert summary["normalized_score"] >= 0.3, summary["normalized_score"]


@pytest.fixture(scope="module")
def dac_airl_source(tmp_path_factory):
    """A tiny state-only DAC-AIRL run on Pendulum-v1 (its exported reward is what the transfer test needs)."""
    tmp = tmp_path_factory.mktemp("dac_airl_source")
    load_recipe("dac").main([*TINY, "discriminator=airl", "state_only=true", "total_frames=200", f"log_dir={tmp}"])
    return tmp / RUN


def test_reward_transfer_trains_on_a_dac_reward(recipe, tmp_path, dac_airl_source):
    """recipes/reward_transfer starts from a DAC run directory: the fresh policy's batches carry g(s) of the DAC
    reward (MaxEnt RL on it), never the env's; form airl is refused with the reason."""
    from torchrl_irl.rewards import LearnedReward

    train = recipe("reward_transfer")
    common = [
        "num_envs=2",
        "frames_per_batch=200",
        "hidden_sizes=[16,16]",
        "critic_epochs=1",
        "total_frames=200",
        "eval_interval=200",
        "eval_episodes=1",
        "final_eval_episodes=1",
        "checkpoint_interval=200",
        "progress=false",
        f"reward_from={dac_airl_source}",
    ]
    with pytest.raises(ValueError, match="count the policy's entropy twice"):
        train.main([*common, "reward_form=airl", f"log_dir={tmp_path / 'refused'}"])
    seen = []
    g = LearnedReward.from_run(dac_airl_source, form="g")
    original = LearnedReward.forward

    def spy(self, td):
        out = original(self, td)
        seen.append((td.clone(), out["next", "reward"].clone()))
        return out

    LearnedReward.forward = spy
    try:
        summary = train.main([*common, "reward_form=g", "entropy_alpha=0.1", f"log_dir={tmp_path}"])
    finally:
        LearnedReward.forward = original
    assert summary["env_steps"] == 200 and summary["reward_form"] == "g" and "DAC-AIRL" in summary["reward_description"]
    assert math.isfinite(summary["final_eval_return"])
    batch, reward = seen[0]
    assert torch.equal(reward, g.compute_reward(batch).reshape(reward.shape))  # the DAC run's g(s), recomputed
