"""Demonstrations from anywhere: plain TorchRL rollouts and collector batches become demo sets."""

from __future__ import annotations

import logging

import pytest
import torch
from torchrl.envs import GymEnv

from torchrl_irl.data import (
    EPISODE_KEY,
    STEP_KEY,
    DemoValidationError,
    load_demos,
    num_episodes,
    save_demos,
    to_demos,
    validate_demos,
)
from torchrl_irl.data.convert import _warned_casts
from torchrl_irl.envs import make_env


@pytest.fixture(scope="module")
def rollouts():
    env = make_env("Pendulum-v1", seed=0)
    return [env.rollout(200) for _ in range(2)]  # whole episodes: Pendulum's time limit is 200


def test_list_of_rollouts_saves_and_loads(rollouts, tmp_path):
    # the path: torch.cat of env.rollout episodes had no 'episode' key; save_demos now writes a set
    # load_demos reads back
    path = save_demos(rollouts, tmp_path / "mine")
    loaded = load_demos(path)
    assert loaded.shape == (400,) and num_episodes(loaded) == 2
    assert torch.equal(loaded[EPISODE_KEY], torch.arange(2).repeat_interleave(200))
    assert torch.equal(loaded[STEP_KEY], torch.arange(200).repeat(2))
    torch.testing.assert_close(loaded["observation"][200:], rollouts[1]["observation"])
    assert set(loaded.keys(True, True)) >= {("next", "terminated"), ("next", "truncated"), ("next", "reward")}
    assert "action_log_prob" not in loaded.keys()  # policy outputs are not demonstration data


def test_one_rollout_across_resets(rollouts):
    # break_when_any_done=False: the env auto-resets, episodes follow one another in one [T] rollout
    env = make_env("CartPole-v1", seed=1)
    td = env.rollout(300, break_when_any_done=False)
    done = td["next", "done"].squeeze(-1)
    last = int(done.nonzero()[-1])
    demos = to_demos(td[: last + 1])
    assert num_episodes(demos) == int(done.sum())
    ends = demos["next", "done"].squeeze(-1)
    assert torch.equal(demos[STEP_KEY][ends.roll(1)][1:], torch.zeros(int(ends.sum()) - 1, dtype=torch.int64))
    # an episode still running at the end is refused with the fix, or dropped on request
    assert not bool(done[-1])  # seeded: the last episode is still running
    with pytest.raises(ValueError, match=r"without \('next', 'done'\).*drop_incomplete=True"):
        to_demos(td)
    assert torch.equal(to_demos(td, drop_incomplete=True)[EPISODE_KEY], demos[EPISODE_KEY])


def test_validate_accepts_a_cat_of_rollouts(rollouts):
    out = validate_demos(torch.cat(rollouts, 0))  # one [400] rollout without episode ids
    assert num_episodes(out) == 2


def test_collector_batch_with_fragments():
    from torchrl.collectors import Collector

    env = make_env("CartPole-v1", seed=0)
    collector = Collector(env, None, frames_per_batch=100, total_frames=200)
    batches = list(collector)
    collector.shutdown()
    # the second batch starts mid-episode: its first episode is a fragment (step_count > 0)
    with pytest.raises(ValueError, match=r"(starts at step_count|without \('next', 'done'\)).*drop_incomplete"):
        to_demos(batches[1])
    demos = to_demos(batches, drop_incomplete=True)
    validate_demos(demos)
    assert int(demos[STEP_KEY].min()) == 0 and demos["next", "done"].sum() == num_episodes(demos)


def test_float64_rollout_warns_once_and_never_in_place(caplog):
    env = GymEnv("InvertedPendulum-v5")  # a plain TorchRL env: float64 MuJoCo observations
    env.set_seed(0)
    td = env.rollout(1000)
    assert td["observation"].dtype == torch.float64
    _warned_casts.clear()
    with caplog.at_level(logging.WARNING):
        with pytest.raises(DemoValidationError, match=r"float64.*lose precision.*to_demos"):
            validate_demos(td)  # an implicit lossy cast is refused ...
        demos = to_demos(td)  # ... the explicit conversion casts, and says so once
        to_demos(td)
    assert demos["observation"].dtype == torch.float32 and td["observation"].dtype == torch.float64
    casts = [r for r in caplog.records if "cast to float32" in r.getMessage()]
    assert len(casts) == 2, [r.getMessage() for r in casts]  # root and next observation, once each
    assert "rounding error" in casts[0].getMessage()


def test_refusals_name_the_fix():
    td = make_env("Pendulum-v1", seed=0).rollout(50)  # stops before the time limit
    with pytest.raises(DemoValidationError, match=r"without \('next', 'done'\).*env.rollout\(max_steps"):
        validate_demos(td)
    with pytest.raises(ValueError, match=r"cannot tell where episodes end"):
        to_demos(td.exclude(("next", "done"), ("next", "truncated")))
    with pytest.raises(ValueError, match=r"required key 'action' is missing"):
        to_demos(td.exclude("action"))
    with pytest.raises(ValueError, match=r"empty list"):
        to_demos([])
    with pytest.raises(ValueError, match=r"expected_return_mean|expert_return_mean"):
        save_demos(td, "unused", metadata={"random_return_mean": 0.0})


def test_demo_source_layout(rollouts, tmp_path):
    from torchrl_irl.data import load_demo_source

    plain = save_demos(rollouts, tmp_path / "plain")
    demos, meta = load_demo_source("Pendulum-v1", demo_path=plain)
    assert meta is None and num_episodes(demos) == 2  # no metadata.json: raw returns
    scored = save_demos(
        rollouts,
        tmp_path / "scored",
        spec={"env_id": "Pendulum-v1"},
        metadata={"expert_return_mean": -150.0, "random_return_mean": -1200.0},
    )
    _, meta = load_demo_source("Pendulum-v1", demo_path=scored)
    assert meta == {"expert_return_mean": -150.0, "random_return_mean": -1200.0}
    with pytest.raises(ValueError, match=r"demos come from env 'Pendulum-v1', the run uses env='CartPole-v1'"):
        load_demo_source("CartPole-v1", demo_path=scored)
    (plain / "metadata.json").write_text('{"expert_return_mean": 1.0}')
    with pytest.raises(ValueError, match=r"\['metadata.json'\] are not in integrity.json"):  # not written by save_demos
        load_demo_source("Pendulum-v1", demo_path=plain)
    from torchrl_irl.integrity import write_manifest

    write_manifest(plain)  # a user who trusts the file they wrote by hand
    with pytest.raises(ValueError, match=r"random_return_mean"):
        load_demo_source("Pendulum-v1", demo_path=plain)
    # an expert no better than random cannot score a run: refused when saved, and when loaded (file edited by hand)
    with pytest.raises(ValueError, match=r"expert_return_mean=-1300.0 must exceed random_return_mean=-1200.0"):
        save_demos(rollouts, tmp_path / "bad", metadata={"expert_return_mean": -1300.0, "random_return_mean": -1200.0})
    (plain / "metadata.json").write_text('{"expert_return_mean": -1200.0, "random_return_mean": -1200.0}')
    write_manifest(plain)
    with pytest.raises(ValueError, match=r"metadata.json: expert_return_mean=-1200.0 must exceed random_return_mean"):
        load_demo_source("Pendulum-v1", demo_path=plain)
    with pytest.raises(FileNotFoundError, match=r"no demonstration set at"):
        load_demo_source("Pendulum-v1", demo_path=tmp_path / "nothing")
