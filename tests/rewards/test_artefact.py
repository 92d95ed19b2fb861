"""A learned reward is an artefact: exported with its keys, statistics and form, reloaded exactly in one call."""

from __future__ import annotations

import json

import pytest
import torch
from torchrl.envs import TransformedEnv

from torchrl_irl.envs import NORM_KEY, ObsNormStats, make_env
from torchrl_irl.integrity import write_manifest
from torchrl_irl.rewards.absorbing import AbsorbingState
from torchrl_irl.rewards.artefact import (
    build_reward_network,
    export_reward,
    probe_transitions,
    read_reward,
    reward_network_spec,
)
from torchrl_irl.rewards.transform import LearnedReward


@pytest.fixture()
def batch(demos):
    return demos[::7].clone()  # raw observations, TED keys, a few terminations=False / truncations


def _trained_gail(demos, *, absorbing=None):
    torch.manual_seed(0)
    spec = reward_network_spec("make_discriminator", 3, 1, hidden_sizes=[16], observation_key=NORM_KEY)
    disc = build_reward_network(spec)
    norm = ObsNormStats.from_observations(demos["observation"])
    reward = LearnedReward(disc, form="gail", normalize="standard", clip=5.0, absorbing=absorbing)
    reward.compute_reward(norm.apply(demos.clone()))  # moves the running statistics off their start
    return spec, disc, norm, reward


def test_gail_reward_reloads_exactly_on_raw_keys(demos, batch, tmp_path):
    absorbing = AbsorbingState(200, discount=0.99)
    absorbing.observe_expert(demos)
    spec, _, norm, reward = _trained_gail(demos, absorbing=absorbing)
    export_reward(tmp_path / "reward", reward, network_spec=spec, description="test GAIL", obs_norm=norm, probe=batch)
    loaded = LearnedReward.from_run(tmp_path)  # a run directory: its reward/ is found
    assert loaded.in_keys == ["observation", "action"] and loaded.description.startswith("test GAIL; values ")
    expected = reward.freeze().compute_reward(norm.apply(batch.clone()))
    assert torch.equal(loaded.compute_reward(batch), expected)
    _, state = read_reward(tmp_path)
    probe, values = probe_transitions(state)
    assert torch.equal(values, expected) and torch.equal(loaded.compute_reward(probe), values)
    assert bool(loaded.frozen) and loaded.absorbing.horizon == 200
    # a TorchRL transform on the raw env: no normalisation transform needed in front of it
    env = TransformedEnv(make_env("Pendulum-v1", seed=0), loaded)
    td = env.rollout(5)
    assert td["next", "reward"].shape == (5, 1) and "env_reward" in td["next"].keys()


def test_gail_reward_with_absorbing_state_gives_its_logit_f(demos, batch, tmp_path):
    """form="f" of a GAIL discriminator is its logit: with an absorbing state it is corrected like the trained form
    (it used to raise 'got form='f', whose value is not a logit'); AIRL's f with an absorbing state still raises."""
    absorbing = AbsorbingState(200, discount=0.99)
    absorbing.observe_expert(demos)
    absorbing.observe_agent(demos[:100].clone().set(("next", "terminated"), torch.ones(100, 1, dtype=torch.bool)))
    spec, disc, norm, reward = _trained_gail(demos, absorbing=absorbing)
    assert absorbing.real_logit_offset != 0  # the correction is visible in the values below
    export_reward(tmp_path / "reward", reward, network_spec=spec, description="GAIL", obs_norm=norm, probe=batch)
    f = LearnedReward.from_run(tmp_path, form="f", normalize="none")
    assert f.absorbing is not None and f.absorbing.real_logit_offset == pytest.approx(absorbing.real_logit_offset)
    logit = disc(norm.apply(batch.clone()))["logits_expert_is_high"]
    assert not batch["next", "terminated"].any()  # no absorbing tail: the corrected logit itself
    assert f.clip == 5.0  # the trained clip is kept
    torch.testing.assert_close(f.compute_reward(batch), (logit + absorbing.real_logit_offset).clamp(-5.0, 5.0))
    with pytest.raises(ValueError, match=r"reading 'reward_f', which is not a logit"):
        LearnedReward(disc, form="f", in_key="reward_f", absorbing=absorbing)


def test_export_is_plain_tensors_and_json(demos, batch, tmp_path):
    spec, _, norm, reward = _trained_gail(demos)
    out = export_reward(tmp_path / "r", reward, network_spec=spec, description="d", obs_norm=norm, probe=batch)
    meta = json.loads((out / "reward.json").read_text())
    assert meta["form"] == "gail" and meta["input_keys"] == ["observation", "action"]
    assert meta["network"]["builder"] == "make_discriminator"
    torch.load(out / "reward.pt", weights_only=True)  # loads without unpickling any object
    with pytest.raises(ValueError, match=r"reads 'observation_norm' but no obs_norm"):
        export_reward(tmp_path / "bad", reward, network_spec=spec, description="d", probe=batch)


def test_airl_forms_and_refusals(demos, batch, tmp_path):
    torch.manual_seed(0)
    spec = reward_network_spec(
        "AIRLRewardNet", 3, 1, discount=0.9, g_hidden_sizes=[8], h_hidden_sizes=[8], observation_key=NORM_KEY
    )
    net = build_reward_network(spec)
    norm = ObsNormStats.from_observations(demos["observation"])
    batch.set("action_log_prob", torch.randn(batch.shape[0], 1))
    reward = LearnedReward(net, form="airl", normalize="none")
    export_reward(tmp_path / "reward", reward, network_spec=spec, description="AIRL", obs_norm=norm, probe=batch)
    normed = norm.apply(batch.clone())
    assert torch.equal(LearnedReward.from_run(tmp_path).compute_reward(batch), reward.compute_reward(normed))
    g = LearnedReward.from_run(tmp_path, form="g")  # the transferable, unshaped part
    assert g.in_keys == ["observation", "action"]
    assert torch.equal(g.compute_reward(batch), net.g(normed.clone())["reward_g"])
    f = LearnedReward.from_run(tmp_path, form="f")
    assert torch.equal(f.compute_reward(batch), net(normed.clone())["reward_f"])
    with pytest.raises(ValueError, match=r"can give \('airl', 'f', 'g'\)"):
        LearnedReward.from_run(tmp_path, form="gail")
    with pytest.raises(FileNotFoundError, match=r"no exported reward at .*nowhere"):
        LearnedReward.from_run(tmp_path / "nowhere")
    (tmp_path / "reward" / "reward.json").write_text(
        json.dumps({**json.loads((tmp_path / "reward" / "reward.json").read_text()), "network": {"builder": "os"}})
    )
    write_manifest(tmp_path / "reward")  # a hand edit with its manifest rewritten: the spec check still refuses
    with pytest.raises(ValueError, match=r"builder 'os' is not one of"):
        LearnedReward.from_run(tmp_path)
