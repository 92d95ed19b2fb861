"""recipes/dac on discrete actions (CartPole-v1, soft Q-learning): a run killed with SIGKILL resumes bit for bit
(replay included) with GAIL's and AIRL's discriminators, the demos' env reward is never read, the exported reward
reloads on raw keys (the one-hot action included), a SAC-only key is refused, and DAC learns CartPole-v1."""

from __future__ import annotations

import math
import os
import signal
import subprocess
import sys
import textwrap

import pytest
from torchrl.checkpoint import Checkpoint

from tests.recipes._adversarial import (
    assert_reward_export,
    assert_same,
    latest_checkpoint,
    poisoned_expert_root,
    read_component,
)
from tests.recipes.conftest import ROOT, TINY_DAC, read_scalars, tb_event_files

ENV = "CartPole-v1"
RUN = f"dac_{ENV}_seed0"
TINY = [f"env={ENV}", *TINY_DAC]

# Run the recipe in a child process that SIGKILLs itself (no handler runs, nothing is flushed) at ``kill_at``
# frames, after the checkpoint of ``kill_at - 50`` and before the next one.
KILLER = textwrap.dedent(
    """
    import os, signal, sys
    from tests.recipes.conftest import load_recipe
    from torchrl_irl.trainers.dac import DACTrainer

    kill_at = int(sys.argv[1])
    end_step = DACTrainer.end_step

    def killed(self, previous, metrics):
        stop = end_step(self, previous, metrics)
        if self.state.step == kill_at:
            os.kill(os.getpid(), signal.SIGKILL)
        return stop

    DACTrainer.end_step = killed
    load_recipe("dac").main(sys.argv[2:])
    """
)


def _replay(run_dir, capacity: int = 400):
    """The run's checkpointed replay, restored (integrity-checked) into a live TorchRL buffer."""
    from torchrl.data import LazyTensorStorage, TensorDictReplayBuffer

    from torchrl_irl.rewards.networks import LOGITS_KEY, make_discriminator
    from torchrl_irl.rewards.transform import LearnedReward
    from torchrl_irl.trainers.dac_data import DAC_OBS_KEY
    from torchrl_irl.trainers.rundir import VerifiedAdapter

    reward = LearnedReward(make_discriminator(5, 2, observation_key=DAC_OBS_KEY), form="f", in_key=LOGITS_KEY)
    buffer = TensorDictReplayBuffer(storage=LazyTensorStorage(capacity), transform=reward)
    path = next((latest_checkpoint(run_dir) / "components").glob("*-replay_buffer"))
    VerifiedAdapter.for_component(buffer).load(
        buffer, path, map_location=None, tensor_load_kwargs={}, args=(), kwargs={}
    )
    return buffer


@pytest.mark.parametrize("discriminator", ["gail", "airl"])
def test_dac_discrete_resume_after_sigkill_equals_uninterrupted(recipe, tmp_path, discriminator):
    """300 frames straight == a run SIGKILLed at 250 frames (last checkpoint: 200) then resumed to 300: Q-network,
    optimisers, discriminator, replay, collector, RNG and counters, bitwise. Also the smoke run (TensorBoard,
    summary) on demos whose env reward is NaN (never read: the losses stay finite), and the exported reward."""
    mod = recipe("dac")
    args = [*TINY, f"discriminator={discriminator}", f"demo_root={poisoned_expert_root(tmp_path, ENV)}"]
    args.append("total_frames=300")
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
    assert latest_checkpoint(stopped / RUN).name.endswith("200")  # the kill came after it, before the next
    resumed = mod.main([*args, "resume=true", f"log_dir={stopped}"])
    assert straight["learner"] == resumed["learner"] == "soft_q"
    assert straight["env_steps"] == resumed["env_steps"] == 300 and resumed["env_steps_this_session"] == 100
    assert straight["sac_steps"] == resumed["sac_steps"] == 100  # (300 − 100 warm-up) · 0.5 soft-Q steps
    assert straight["eval_curve"] == resumed["eval_curve"]
    assert straight["absorbing_entries"] == resumed["absorbing_entries"] > 0  # the random warm-up drops the pole
    assert math.isfinite(straight["final_eval_return"])
    assert straight["final_eval_return"] == resumed["final_eval_return"]
    a, b = tmp_path / "straight" / RUN, stopped / RUN
    assert tb_event_files(a) and (a / "summary.json").exists()
    scalars = read_scalars(a)
    for tag in ("discriminator/loss_discriminator", "softq/loss_qvalue", "softq/reward_mean"):
        assert scalars[tag] and all(math.isfinite(v) for _, v in scalars[tag]), tag
    names = set(Checkpoint.manifest(latest_checkpoint(a))["components"])
    assert {"softq_loss", "softq_optim", "softq_update", "discriminator", "replay_buffer", "collector"} <= names
    assert not names & {"sac_loss", "sac_optim"}
    for name in names:
        if name == "replay_buffer":
            ra, rb = _replay(a), _replay(b)
            assert len(ra) == len(rb) == 300 + straight["absorbing_entries"]  # one self-loop row per fall
            assert_same(ra.storage[: len(ra)].to_dict(), rb.storage[: len(rb)].to_dict(), name)
            assert_same(ra.state_dict()["_writer"], rb.state_dict()["_writer"], name)
            continue
        sa, sb = read_component(a, name), read_component(b, name)
        if name == "state":
            sa.pop("wall_time_s"), sb.pop("wall_time_s")
        assert_same(sa, sb, name)
    assert_reward_export(a, 300, "discriminator")  # from_run reads the raw one-hot action


def test_dac_discrete_refuses_sac_only_keys(recipe, tmp_path):
    """On discrete actions the learner is soft Q-learning: a changed SAC-only key is refused, not ignored."""
    with pytest.raises(ValueError, match=r"alpha_init=0.5: CartPole-v1 has .*discrete.*soft_q_alpha"):
        recipe("dac").main([*TINY, "alpha_init=0.5", "total_frames=200", f"log_dir={tmp_path}"])


@pytest.mark.parametrize("seed", [0, pytest.param(1, marks=pytest.mark.slow)])
def test_dac_learns_cartpole(recipe, tmp_path, seed):
    """Soft Q-learning on the discriminator-priced replay, 4 demos (the shipped CartPole-v1 expert), 3000 env steps
    (500 random, then 2500 soft-Q and discriminator steps): >= 0.5 expert-normalised (random 0, the shipped expert 1).

    Final scores (5 episodes) with these exact settings, seeds 0 / 1: 0.935 / 0.680 (106 / 71 absorbing entries),
    about 50 s of CPU each (4.5 min wall on the shared 2-core machine at load 5-6). The curve is not monotone on
    either seed (3-episode evaluations every 500 steps, seed 0: 0.48, 0.16, 0.78, 0.73 at 1500-3000), and with
    these settings and 5000 env steps seed 0 fell back to 0.28 while seed 1 reached 1.0: the threshold is set below
    both seeds' 3000-step scores, not at 0.9. Seed 0 runs in the default suite, seed 1 with ``-m slow``.
    """
    summary = recipe("dac").main(
        [
            f"env={ENV}",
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
    assert summary["learner"] == "soft_q" and summary["saw_termination"] and summary["absorbing_entries"] > 0
    assert summary["normalized_score"] >= 0.5, summary["normalized_score"]
