"""PackedTrajectories: [n, H] trajectories kept by their real steps, given back exactly, refused when they cannot be."""

from __future__ import annotations

import pytest
import torch
from tensordict import TensorDict

from torchrl_irl.data.trajectories import PackedTrajectories, TrajectoryInfo, episodes_to_trajectories

H, OBS, ACT = 12, 3, 2


def _trajectories(lengths: list[int], terminated: list[bool], seed: int = 0) -> TensorDict:
    """The padded layout _pad writes: real steps, then absorbing (terminated) or padding (mask false) zeros."""
    g = torch.Generator().manual_seed(seed)
    n = len(lengths)
    real = torch.arange(H) < torch.tensor(lengths)[:, None]
    term = torch.tensor(terminated)[:, None]
    obs = torch.randn(n, H, OBS, generator=g) * real[..., None]
    action = torch.randn(n, H, ACT, generator=g) * real[..., None]
    nested = torch.randint(1, 5, (n, H), generator=g) * real
    return TensorDict(
        {
            "observation": obs,
            "action": action,
            ("inputs", "count"): nested,
            "mask": real | term,
            "absorbing": ~real & term,
        },
        [n, H],
    )


def test_round_trip_is_exact_and_storage_holds_only_real_steps():
    lengths, terminated = [12, 3, 1, 7, 12, 12], [False, True, True, True, True, False]
    td = _trajectories(lengths, terminated)
    packed = PackedTrajectories(H, capacity=2)  # grows by doubling, keeping every step
    packed.extend(td[:4])
    packed.extend(td[4:])
    assert len(packed) == 6 and packed.num_steps == sum(lengths) and packed.capacity >= sum(lengths)
    assert packed.length.tolist() == lengths
    assert packed.absorbing_tail.tolist() == [False, True, True, True, False, False]  # L = H: no tail
    idx = torch.tensor([3, 0, 3, 5, 1])
    assert (packed[idx] == td[idx]).all()
    assert (packed[slice(None)] == td).all() and (packed[1:3] == td[1:3]).all()
    empty = packed[torch.zeros(0, dtype=torch.int64)]
    assert empty.shape == (0, H) and set(empty.keys(True, True)) == set(td.keys(True, True))
    steps, owner = packed.steps(torch.tensor([1, 2]))
    assert steps.shape == (4,) and owner.tolist() == [0, 0, 0, 1]
    torch.testing.assert_close(steps["observation"], td["observation"][1:3][td["mask"][1:3] & ~td["absorbing"][1:3]])


def test_padding_tails_and_a_missing_absorbing_key_round_trip():
    td = _trajectories([4, 12, 2], [False, False, False])  # mask-false padding after 4 and 2 steps
    packed = PackedTrajectories(H)
    packed.extend(td)
    assert packed.num_steps == 18 and not packed.absorbing_tail.any()
    assert (packed[slice(None)] == td).all()
    plain = PackedTrajectories(H)
    plain.extend(td.exclude("absorbing"))  # absorbing optional: nothing absorbs
    assert (plain[slice(None)]["mask"] == td["mask"]).all()


def test_state_dict_holds_steps_not_n_times_h_and_round_trips():
    td = _trajectories([2, 12, 1], [True, False, True])
    packed = PackedTrajectories(H, capacity=1)
    packed.extend(td)
    state = packed.state_dict()
    assert state["steps"]["observation"].shape == (15, OBS)  # 2 + 12 + 1 rows, not 3 x 12
    other = PackedTrajectories(H)
    other.load_state_dict(state)
    assert (other[slice(None)] == td).all() and other.num_steps == 15
    other.extend(td[:1])  # and it keeps growing after a resume
    assert (other[torch.tensor([3])] == td[:1]).all()
    state["length"] = state["length"] + 1
    with pytest.raises(ValueError, match="damaged"):
        PackedTrajectories(H).load_state_dict(state)
    state = packed.state_dict()
    state["start"] = state["start"].flip(0)  # lengths add up, starts do not follow them
    with pytest.raises(ValueError, match="damaged"):
        PackedTrajectories(H).load_state_dict(state)


def test_matches_episodes_to_trajectories_layout():
    lengths = [5, 12, 3]
    n = sum(lengths)
    episode = torch.repeat_interleave(torch.arange(3), torch.tensor(lengths))
    step = torch.cat([torch.arange(k) for k in lengths])
    last = torch.cat([torch.arange(k) == k - 1 for k in lengths])
    flat = TensorDict(
        {
            "observation": torch.randn(n, OBS),
            "action": torch.randn(n, ACT),
            "episode": episode,
            "step": step,
            ("next", "terminated"): (last & (episode != 1))[:, None],
            ("next", "truncated"): (last & (episode == 1))[:, None],
            ("next", "done"): last[:, None],
        },
        [n],
    )
    traj, info = episodes_to_trajectories(flat, H, ["observation", "action"], where="test demos")
    assert isinstance(info, TrajectoryInfo)
    packed = PackedTrajectories(H)
    packed.extend(traj)
    assert packed.num_steps == n and (packed[slice(None)] == traj).all()


def test_refuses_what_it_could_not_give_back():
    packed = PackedTrajectories(H)
    td = _trajectories([3, 4], [True, True])
    hole = td.clone()
    hole["absorbing"][0, 1] = True  # an absorbing step before a real one
    with pytest.raises(ValueError, match="trajectory 0 has a real step after"):
        packed.extend(hole)
    mixed = td.clone()
    mixed["mask"][1, -1] = False  # absorbing, then padding
    mixed["absorbing"][1, -1] = False
    with pytest.raises(ValueError, match="trajectory 1 ends in a mix"):
        packed.extend(mixed)
    dirty = td.clone()
    dirty["observation"][1, 6] = 1.0  # data on an absorbing step
    with pytest.raises(ValueError, match="'observation' is not zero on padding or absorbing steps"):
        packed.extend(dirty)
    with pytest.raises(ValueError, match=r"expected trajectories \[n, 12\]"):
        packed.extend(td[:, :5])
    with pytest.raises(KeyError, match="lack 'mask'"):
        packed.extend(td.exclude("mask"))
    packed.extend(td)
    with pytest.raises(KeyError, match="the stored ones"):
        packed.extend(td.exclude("action"))
    assert len(packed) == 2  # the refusals stored nothing
    with pytest.raises(ValueError, match="horizon"):
        PackedTrajectories(0)
    with pytest.raises(ValueError, match="capacity"):
        PackedTrajectories(H, capacity=0)
