from __future__ import annotations

import torch
from tensordict import TensorDict

from torchrl_irl.objectives import IQLearnLoss
from torchrl_irl.rewards.artefact import build_reward_network, read_reward, reward_network_spec
from torchrl_irl.rewards.soft_q import IQ_REWARD_KEY, SoftQReward
from torchrl_irl.rewards.transform import LearnedReward
from torchrl_irl.trainers.iq_learn import IQLearnNetworks, export_iq_reward

GAMMA, ALPHA = 0.9, 0.3


def _batch(n: int = 12) -> TensorDict:
    g = torch.Generator().manual_seed(0)
    return TensorDict(
        {
            "observation": torch.randn(n, 4, generator=g),
            "action": torch.nn.functional.one_hot(torch.randint(2, (n,), generator=g), 2),
            "next": {
                "observation": torch.randn(n, 4, generator=g),
                "terminated": torch.rand(n, 1, generator=g) < 0.3,
                "truncated": torch.rand(n, 1, generator=g) < 0.3,
            },
        },
        [n],
    )


def test_soft_q_reward_equals_the_loss_recovered_reward():
    torch.manual_seed(0)
    net = SoftQReward(2, 4, gamma=GAMMA, alpha=ALPHA, hidden_sizes=(16,))
    loss = IQLearnLoss(net.qvalue, gamma=GAMMA, alpha=ALPHA, use_target_network=False)
    td = _batch()
    with torch.no_grad():
        r = net(td.clone())[IQ_REWARD_KEY]
    assert r.shape == (12, 1)
    torch.testing.assert_close(r.squeeze(-1), loss.recovered_reward(td))
    idx = td.clone()
    idx["action"] = idx["action"].argmax(-1)
    with torch.no_grad():
        torch.testing.assert_close(net(idx)[IQ_REWARD_KEY], r)


def test_export_and_load_reproduce_the_trained_reward(tmp_path):
    spec = reward_network_spec("SoftQReward", 2, 4, gamma=GAMMA, alpha=ALPHA, hidden_sizes=[16])
    torch.manual_seed(1)
    net = build_reward_network(spec)
    nets = IQLearnNetworks(net.qvalue, None, net.qvalue, net, spec)
    demos = _batch(40)
    out = export_iq_reward(tmp_path, nets, demos, env_id="CartPole-v1", steps=7, seed=0)
    assert out == tmp_path / "reward"
    loaded = LearnedReward.from_run(tmp_path)
    td = _batch(9)
    with torch.no_grad():
        expected = net(td.clone())[IQ_REWARD_KEY]
    torch.testing.assert_close(loaded(td.clone())["next", "reward"], expected)
    spec_read, _ = read_reward(tmp_path / "reward")
    assert spec_read["form"] == "f" and spec_read["frames"] == 7


def test_continuous_runs_export_nothing(tmp_path):
    nets = IQLearnNetworks(torch.nn.Linear(1, 1), torch.nn.Linear(1, 1), torch.nn.Linear(1, 1), None, None)
    assert export_iq_reward(tmp_path, nets, _batch(), env_id="Pendulum-v1", steps=1, seed=0) is None
    assert not (tmp_path / "reward").exists()
