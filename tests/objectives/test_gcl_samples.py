"""GCL's D_samp (SampleBank) stores trajectories by their real steps: same log q, memory and checkpoints in
proportion to the transitions, older padded checkpoints still load."""

from __future__ import annotations

import torch
from tensordict import TensorDict
from torchrl.data import Bounded

from torchrl_irl.data.trajectories import TrajectoryInfo
from torchrl_irl.networks import make_actor
from torchrl_irl.trainers.gcl import sample_bank_capacity
from torchrl_irl.trainers.gcl_samples import SampleBank, trajectory_log_prob

OBS, ACT = 3, 1


def _actor(seed: int = 0):
    torch.manual_seed(seed)
    spec = Bounded(-2.0, 2.0, shape=(ACT,))
    return make_actor(spec, OBS, hidden_sizes=(8,), state_dependent_scale=False)


def _terminating(lengths: list[int], horizon: int, seed: int) -> tuple[TensorDict, TrajectoryInfo]:
    """Episodes that terminate after ``lengths`` steps, padded with absorbing steps as episodes_to_trajectories
    does (a hopper that falls early)."""
    g = torch.Generator().manual_seed(seed)
    n = len(lengths)
    length = torch.tensor(lengths)
    real = torch.arange(horizon) < length[:, None]
    term = length < horizon
    td = TensorDict(
        {
            "observation": torch.randn(n, horizon, OBS, generator=g) * real[..., None],
            "action": (torch.rand(n, horizon, ACT, generator=g) * 4 - 2) * real[..., None],
            "mask": real | term[:, None],
            "absorbing": ~real & term[:, None],
        },
        [n, horizon],
    )
    info = TrajectoryInfo(length, term, torch.zeros(n, dtype=torch.float64), torch.zeros(n, dtype=torch.bool))
    return td, info


def _filled_bank(horizon: int = 40, capacity: int = 4):
    actor = _actor()
    demos, _ = _terminating([horizon, horizon], horizon, 0)
    bank = SampleBank(actor, demos, demo_density=_actor(1), capacity=capacity)
    batches = []
    for k, lengths in enumerate(([3, 1, 40, 7], [2, 5, 5], [40, 1])):
        bank.register_policy()
        traj, info = _terminating(lengths, horizon, 10 + k)
        info.log_q = trajectory_log_prob(actor, traj)
        bank.extend(traj, info)
        batches.append(traj)
        with torch.no_grad():  # the RL step changes the sampler
            for p in actor.parameters():
                p.add_(0.1 * torch.randn_like(p))
    return bank, batches, demos, actor


def test_bank_keeps_real_steps_only_and_gives_back_the_padded_trajectories():
    bank, batches, _, _ = _filled_bank()
    everything = torch.cat(batches)
    assert len(bank) == 9 and bank.num_steps == 104  # 3+1+40+7 + 2+5+5 + 40+1, not 9 x 40
    assert bank.replay_buffer.storage.shape[0] >= 104  # the TorchRL storage grew from 4 steps, by doubling
    assert (bank.trajectories() == everything).all()
    idx = torch.tensor([8, 0, 4])
    assert (bank.trajectories(idx) == everything[idx]).all()
    assert bank.stats()["samples/num_steps"] == 104.0


def test_log_q_of_stored_steps_equals_scoring_the_padded_trajectories_bitwise():
    bank, batches, _, _ = _filled_bank()
    everything = torch.cat(batches)
    assert bank.register_policy() == 3  # scores the 9 stored trajectories from their packed steps
    probe = _actor()
    for kappa, state in enumerate(bank.snapshots):
        probe.load_state_dict(state)
        padded = trajectory_log_prob(probe, everything)
        if kappa == 3:  # the same steps in the same order and chunks as the padded layout: the same sums
            assert torch.equal(bank.table[:, kappa], padded)
        else:  # built batch by batch (other matmul shapes): equal to float32 rounding of the per-step terms
            torch.testing.assert_close(bank.table[:, kappa], padded, rtol=1e-6, atol=1e-5)


def test_checkpoint_is_in_proportion_to_the_steps_and_round_trips():
    bank, _, demos, actor = _filled_bank()
    state = bank.state_dict()
    assert state["storage"]["steps"]["observation"].shape == (104, OBS)
    assert "trajectories" not in state
    resumed = _actor()
    resumed.load_state_dict(actor.state_dict())  # the trainer restores the actor beside the bank
    other = SampleBank(resumed, demos, demo_density=_actor(1))
    other.load_state_dict(state)
    assert (other.trajectories() == bank.trajectories()).all() and other.num_steps == 104
    idx = torch.tensor([1, 8, 8])
    for a, b in zip(other.background_log_q(idx, num_demos=2), bank.background_log_q(idx, num_demos=2), strict=True):
        assert torch.equal(a, b)
    # the resumed bank scores its stored steps under the next policy exactly as the original does
    assert other.register_policy() == bank.register_policy() == 3
    assert torch.equal(other.table, bank.table)


def test_a_padded_checkpoint_of_an_older_version_still_loads():
    bank, _, demos, _ = _filled_bank()
    state = bank.state_dict()
    old = {k: v for k, v in state.items() if k != "storage"}
    old["capacity"] = 16  # the old layout: [n, H] padded trajectories and their capacity
    old["trajectories"] = bank.trajectories().to_dict()
    other = SampleBank(_actor(), demos, demo_density=_actor(1))
    other.load_state_dict(old)
    assert (other.trajectories() == bank.trajectories()).all() and other.num_steps == 104


def test_short_episodes_in_a_long_horizon_cost_steps_not_horizons():
    """The memory fault this layout fixes: 2000 falls after 2 steps of a 1000-step horizon are 4000 rows."""
    horizon = 1000
    actor = _actor()
    demos, _ = _terminating([horizon], horizon, 0)
    bank = SampleBank(actor, demos, capacity=sample_bank_capacity(2048, 1, 4096, horizon))
    bank.register_policy()
    for seed in range(4):
        traj, info = _terminating([2] * 500, horizon, seed)
        bank.extend(traj, info)
    assert len(bank) == 2000 and bank.num_steps == 4000
    assert bank.replay_buffer.storage.shape[0] <= 8192  # the old layout held [2000+, 1000] rows
    state = bank.state_dict()
    assert sum(v.numel() for v in state["storage"]["steps"].values()) == 4000 * (OBS + ACT)


def test_sample_bank_capacity_reserves_the_collected_steps_within_a_cap():
    assert sample_bank_capacity(2048, 1, 100_000, 1000) == 2048 * 49 + 1000
    assert sample_bank_capacity(2048, 4, 10_000_000, 1000) == 1 << 20  # longer runs double as they fill
    assert sample_bank_capacity(10, 1, 10, 500) == 510
