"""Big demonstration sets: chunked write, read in place (memmap, no copy), chunked validation and statistics, and BC
and GAIL trained from a set that is never loaded whole (benchmarks/big_demos.py runs the 1M-transition version)."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch
from tensordict import MemoryMappedTensor, TensorDict
from torchrl.objectives import ClipPPOLoss
from torchrl.objectives.value import GAE

from torchrl_irl.collectors import GymVectorCollector
from torchrl_irl.data import DemoValidationError, load_demos
from torchrl_irl.data.keys import EPISODE_KEY, STEP_KEY
from torchrl_irl.data.memmap import (
    add_normalized_observations,
    episode_chunks,
    obs_norm_from_demos,
    open_demos,
    save_demos_chunked,
)
from torchrl_irl.envs import NORM_KEY, ObsNormStats, make_env
from torchrl_irl.integrity import IntegrityError, write_manifest
from torchrl_irl.networks import make_actor, make_value
from torchrl_irl.objectives.bc import BehaviorCloningLoss
from torchrl_irl.objectives.gail import GAILDiscriminatorLoss
from torchrl_irl.rewards.networks import make_discriminator
from torchrl_irl.rewards.transform import LearnedReward
from torchrl_irl.trainers.adversarial import AdversarialTrainer
from torchrl_irl.trainers.base import TrainerHooks
from torchrl_irl.trainers.bc import BCTrainer
from torchrl_irl.trainers.updates import DiscriminatorUpdate, PPOUpdate

EP_LEN = 200  # Pendulum's time limit: every synthetic episode is truncated, as the expert's are


def pendulum_chunks(num_transitions: int, chunk: int, seed: int = 0):
    """Pendulum-shaped demo transitions in the TED demo format, ``chunk`` rows at a time (random values)."""
    g = torch.Generator().manual_seed(seed)
    for start in range(0, num_transitions, chunk):
        idx = torch.arange(start, min(start + chunk, num_transitions))
        n = idx.numel()
        step = idx % EP_LEN
        last = (step == EP_LEN - 1) | (idx == num_transitions - 1)
        yield TensorDict(
            {
                "observation": torch.randn(n, 3, generator=g) * 2 + 1,
                "action": torch.rand(n, 1, generator=g) * 4 - 2,
                EPISODE_KEY: idx // EP_LEN,
                STEP_KEY: step,
                "next": {
                    "observation": torch.randn(n, 3, generator=g),
                    "reward": torch.randn(n, 1, generator=g),
                    "done": last[:, None],
                    "terminated": torch.zeros(n, 1, dtype=torch.bool),
                    "truncated": last[:, None],
                },
            },
            [n],
        )


@pytest.fixture(scope="module")
def big_set(tmp_path_factory):
    path = tmp_path_factory.mktemp("demos") / "set"
    save_demos_chunked(pendulum_chunks(50_000, 8192), path, num_transitions=50_000)
    return path


def test_chunked_write_reads_back_in_place_and_equals_the_chunks(big_set):
    demos = open_demos(big_set, env=make_env("Pendulum-v1"), chunk_size=10_000)
    assert demos.shape == (50_000,)
    assert all(isinstance(v, MemoryMappedTensor) for v in demos.values(True, True)), "opened without copying"
    expected = torch.cat(list(pendulum_chunks(50_000, 8192)))
    assert (demos.to_tensordict() == expected).all()
    assert (load_demos(big_set) == expected).all()  # the same on-disk format as save_demos


def test_chunked_statistics_equal_the_in_memory_ones(big_set):
    demos = open_demos(big_set, validate=False)
    ref = ObsNormStats.from_observations(demos.get("observation").clone())
    got = obs_norm_from_demos(demos, chunk_size=7_000)
    torch.testing.assert_close(got.loc, ref.loc, rtol=1e-5, atol=1e-5)
    torch.testing.assert_close(got.scale, ref.scale, rtol=1e-5, atol=1e-5)


def test_episode_chunks_cut_at_episode_ends(big_set):
    demos = open_demos(big_set, validate=False)
    spans = episode_chunks(demos, chunk_size=1_000)
    assert spans[0][0] == 0 and spans[-1][1] == 50_000
    assert all(a[1] == b[0] for a, b in zip(spans, spans[1:], strict=False))
    done = demos.get(("next", "done")).reshape(-1)
    assert all(bool(done[stop - 1]) for _, stop in spans)


def test_chunked_validation_names_the_rows(tmp_path):
    path = tmp_path / "bad"
    save_demos_chunked(pendulum_chunks(4_000, 1_000), path, num_transitions=4_000)
    obs = np.memmap(next((path / "data").glob("observation.memmap")), dtype=np.float32, mode="r+")
    obs[3 * 2_000 + 5] = np.nan  # transition 2001 (3 floats per row)
    obs.flush()
    del obs
    with pytest.raises(IntegrityError, match="observation.memmap"):  # edited after the write: the manifest says so
        open_demos(path, chunk_size=2_000)
    write_manifest(path)  # a set the user vouches for, NaN included: validation still refuses it, naming the rows
    with pytest.raises(DemoValidationError, match=r"rows 2000:4000.*NaN"):
        open_demos(path, chunk_size=2_000)


def test_open_demos_refuses_a_planted_pickle(tmp_path):
    path = tmp_path / "set"
    save_demos_chunked(pendulum_chunks(2_000, 1_000), path, num_transitions=2_000)
    (path / "data" / "payload.pickle").write_bytes(b"not even a real pickle")
    write_manifest(path)  # even with the manifest rewritten to match, pickled content is refused unread
    with pytest.raises(IntegrityError, match="pickled content"):
        open_demos(path)


def test_chunked_write_refuses_a_wrong_count(tmp_path):
    with pytest.raises(ValueError, match="3000 rows written, expected num_transitions=4000"):
        save_demos_chunked(pendulum_chunks(3_000, 1_000), tmp_path / "short", num_transitions=4_000)
    assert not (tmp_path / "short").exists()


def test_bc_and_gail_train_from_memmap_demos(big_set, tmp_path):
    """Both learners sample the set in place: their demos stay memmap-backed, their losses finite."""
    torch.manual_seed(0)
    demos = open_demos(big_set)
    obs_norm = obs_norm_from_demos(demos)
    demos = add_normalized_observations(demos, obs_norm, tmp_path / "norm")
    assert isinstance(demos.get(NORM_KEY), MemoryMappedTensor)
    env = make_env("Pendulum-v1")
    spec = env.action_spec_unbatched

    # BC: minibatches of rows read from the files
    actor = make_actor(spec, 3, hidden_sizes=(16,), activation="tanh", in_key=NORM_KEY)
    best = make_actor(spec, 3, hidden_sizes=(16,), activation="tanh", in_key=NORM_KEY)
    loss = BehaviorCloningLoss(actor)
    result = BCTrainer(
        loss,
        demos,
        None,
        torch.optim.Adam(loss.parameters(), lr=1e-3),
        num_steps=40,
        batch_size=256,
        best_actor=best,
        val_interval=20,
        generator=torch.Generator().manual_seed(0),
        hooks=TrainerHooks(progress=False),
    ).train()
    assert result.steps == 40

    # GAIL: the discriminator samples the expert side from the files
    actor = make_actor(spec, 3, hidden_sizes=(16,), activation="tanh", in_key=NORM_KEY, state_dependent_scale=False)
    critic = make_value(3, hidden_sizes=(16,), in_key=NORM_KEY)
    disc = make_discriminator(3, 1, hidden_sizes=(16,), observation_key=NORM_KEY)
    disc_loss = GAILDiscriminatorLoss(disc, expert_batch_size=256, agent_batch_size=256)
    update = DiscriminatorUpdate(disc_loss, torch.optim.Adam(disc.parameters(), lr=3e-4), expert=demos, num_updates=2)
    assert isinstance(update.expert.get("observation"), MemoryMappedTensor)
    collector = GymVectorCollector(
        "Pendulum-v1", actor, num_envs=2, frames_per_batch=256, total_frames=512, obs_norm=obs_norm, seed=0
    )
    ppo_loss = ClipPPOLoss(actor, critic)
    ppo = PPOUpdate(ppo_loss, torch.optim.Adam(ppo_loss.parameters(), lr=3e-4), num_epochs=1, minibatch_size=128)
    trainer = AdversarialTrainer(
        collector,
        reward_update=update,
        reward_transform=LearnedReward(disc, form="gail", normalize="standard"),
        value_estimator=GAE(gamma=0.95, lmbda=0.95, value_network=critic, average_gae=False),
        policy_update=ppo,
        progress=False,
    )
    metrics = []
    trainer.on_batch = lambda batch, m: metrics.append(m)
    state = trainer.train()
    assert state.frames == 512 and len(metrics) == 2
    assert all(math.isfinite(m["discriminator/loss_discriminator"]) for m in metrics)


@pytest.mark.slow
def test_one_million_transitions_train_bc_and_gail_with_bounded_memory(tmp_path):
    """benchmarks/big_demos.py at 1M transitions (HalfCheetah shapes) beside 250k: the process's own memory grows by
    under 10% of the extra set size while BC and GAIL sample it (read in place, never loaded whole)."""
    import json
    import subprocess
    import sys
    from pathlib import Path

    root = Path(__file__).resolve().parents[2]
    out = tmp_path / "big_demos.json"
    cmd = [sys.executable, str(root / "benchmarks" / "big_demos.py"), "--bc-steps", "500", "--gail-iterations", "2"]
    subprocess.run([*cmd, "--out", str(tmp_path / "set"), "--json", str(out)], check=True, cwd=root)
    raw = json.loads(out.read_text())
    assert raw["transitions"] == 1_000_000 and raw["set_bytes"] > 150 * 2**20
    assert raw["compare"]["transitions"] == 250_000
    assert raw["growth_per_extra_set_byte"] < 0.1 and raw["not_loaded_whole"], raw
