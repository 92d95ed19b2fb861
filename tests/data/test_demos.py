from __future__ import annotations

import json

import pytest
import torch
from tensordict import TensorDict

from torchrl_irl.data import (
    EPISODE_KEY,
    STEP_KEY,
    DemoValidationError,
    demo_replay_buffer,
    load_demos,
    num_episodes,
    save_demos,
    select_episodes,
    subsample,
    terminated_episode_lengths,
)
from torchrl_irl.envs import NORM_KEY, ObsNormStats


def test_collected_demos_are_ted(demos):
    assert demos.batch_dims == 1 and demos.numel() == 600
    assert num_episodes(demos) == 3
    assert demos["observation"].dtype == torch.float32
    # each episode ends with done (here: the time limit, a truncation, never a termination)
    ends = demos[STEP_KEY] == 199
    assert demos["next", "truncated"].squeeze(-1)[ends].all()
    assert not demos["next", "terminated"].any()
    assert not demos["next", "done"].squeeze(-1)[~ends].any()
    # next observation of step t is the observation of step t+1 inside an episode
    same_ep = demos[EPISODE_KEY][1:] == demos[EPISODE_KEY][:-1]
    torch.testing.assert_close(demos["next", "observation"][:-1][same_ep], demos["observation"][1:][same_ep])


def test_save_load_round_trip_is_memmap_without_pickle(demos, tmp_path):
    path = save_demos(demos, tmp_path / "demos", spec={"env_id": "Pendulum-v1"})
    files = [p for p in path.rglob("*") if p.is_file()]
    assert files and not any(p.suffix in (".pkl", ".pt", ".pickle") for p in files)
    loaded = load_demos(path)
    assert (loaded == demos).all()
    assert json.loads((path / "demo_spec.json").read_text())["env_id"] == "Pendulum-v1"
    # saving again over an existing set replaces it whole and leaves no staging directory behind
    save_demos(demos[:400], path)
    assert load_demos(path).numel() == 400
    assert sorted(p.name for p in tmp_path.iterdir()) == ["demos"]


def test_load_missing_path_names_it(tmp_path):
    with pytest.raises(FileNotFoundError, match="no demonstration set at"):
        load_demos(tmp_path / "nope")


def test_select_first_episodes(demos):
    two = select_episodes(demos, 2)
    assert num_episodes(two) == 2 and two.numel() == 400
    assert torch.equal(torch.unique(two[EPISODE_KEY]), torch.tensor([0, 1]))
    with pytest.raises(ValueError, match="num_demos"):
        select_episodes(demos, 4)
    with pytest.raises(ValueError, match="num_demos"):
        select_episodes(demos, 0)


def test_subsample_every_20th_pair(demos):
    sub = subsample(demos, 20, generator=torch.Generator().manual_seed(0))
    assert sub.numel() == 3 * 10
    for ep in range(3):
        steps = sub[STEP_KEY][sub[EPISODE_KEY] == ep]
        assert (steps.diff() == 20).all()
    fixed = subsample(demos, 20, offset=0)
    assert (fixed[STEP_KEY] % 20 == 0).all()
    assert subsample(demos, 1) is demos
    with pytest.raises(ValueError, match="every"):
        subsample(demos, 0)


def test_replay_buffer_samples_uniformly_and_normalises(demos):
    stats = ObsNormStats.from_observations(demos["observation"])
    rb = demo_replay_buffer(demos, 64, obs_norm=stats)
    batch = rb.sample()
    assert batch.shape == (64,)
    torch.testing.assert_close(batch[NORM_KEY], (batch["observation"] - stats.loc) / stats.scale)
    torch.manual_seed(0)
    counts = torch.zeros(demos.numel())
    for _ in range(200):
        idx = rb.sample(return_info=True)[1]["index"]
        counts += torch.bincount(torch.as_tensor(idx), minlength=demos.numel())
    # uniform: every transition drawn, and the two halves are drawn equally often (within 5%)
    assert (counts > 0).all()
    half = demos.numel() // 2
    assert abs(counts[:half].sum() / counts[half:].sum() - 1) < 0.05


def test_replay_buffer_refuses_batch_larger_than_demos(demos):
    with pytest.raises(DemoValidationError, match=r"demo_batch_size: 1000 is larger than the demonstration set \(600"):
        demo_replay_buffer(demos, 1000)


def test_save_demos_with_env_derives_spec_id_and_scoring_returns(tmp_path):
    """``save_demos(demos, path, env=...)``: no source needed for the spec, the env id or a seeded random return."""
    from torchrl_irl.data import collect_demos, load_demo_source, save_demos
    from torchrl_irl.envs import make_env

    env = make_env("Pendulum-v1", seed=0)
    demos = collect_demos(None, env, 2, seed=0, progress=False)  # a random "expert": its own return is what scores 1
    # a random "expert" is no better than random: no metadata (raw returns), said in the log, never a bad score
    path = save_demos(demos, tmp_path / "random", env=env)
    assert json.loads((path / "demo_spec.json").read_text())["env_id"] == "Pendulum-v1"
    loaded, meta = load_demo_source("Pendulum-v1", demo_path=path)
    assert loaded.shape == demos.shape
    # better demos (the random ones with their rewards raised) get an expert return and a seeded random baseline
    good = demos.clone()
    good["next", "reward"] = good["next", "reward"] + 10.0
    path = save_demos(good, tmp_path / "good", env="Pendulum-v1", random_episodes=3, seed=1)
    meta = json.loads((path / "metadata.json").read_text())
    again = json.loads(
        save_demos(good, tmp_path / "again", env="Pendulum-v1", random_episodes=3, seed=1)
        .joinpath("metadata.json")
        .read_text()
    )
    assert meta["random_return_mean"] == again["random_return_mean"]  # seeded
    assert meta["env_id"] == "Pendulum-v1" and meta["expert_return_mean"] > meta["random_return_mean"]
    _, meta_loaded = load_demo_source("Pendulum-v1", demo_path=path)
    assert meta_loaded["expert_return_mean"] == pytest.approx(meta["expert_return_mean"])


def test_save_demos_refuses_an_env_whose_id_it_cannot_tell(tmp_path, demos):
    from torchrl_irl.data import save_demos

    class Anonymous:  # an env that says neither its gymnasium id nor its dm-control domain and task
        pass

    with pytest.raises(ValueError, match="cannot tell the env id"):
        save_demos(demos, tmp_path / "x", env=Anonymous())


def test_terminated_episode_lengths_counts_falls_not_time_limits():
    lengths, ends = [5, 3, 4, 2], [False, True, False, True]  # episodes 1 and 3 terminate, 0 and 2 are cut
    episode = torch.repeat_interleave(torch.arange(4), torch.tensor(lengths))
    last = torch.cat([torch.arange(k) == k - 1 for k in lengths])
    terminated = last & torch.repeat_interleave(torch.tensor(ends), torch.tensor(lengths))
    demos = TensorDict({"episode": episode, ("next", "terminated"): terminated[:, None]}, [sum(lengths)])
    assert terminated_episode_lengths(demos).tolist() == [3, 2]
    demos["next", "terminated"].zero_()
    assert terminated_episode_lengths(demos).tolist() == []
