from __future__ import annotations

import pytest
import torch
from _loss_contract import LossContract, total_loss
from tensordict import TensorDict
from tensordict.nn import TensorDictModule
from torch import nn
from torchrl.data import Bounded, Categorical
from torchrl.modules import ProbabilisticActor
from torchrl.modules.distributions import Delta, TanhDelta

from torchrl_irl.modules import policy_log_prob
from torchrl_irl.networks import make_actor
from torchrl_irl.objectives.airl import AIRLDiscriminatorLoss
from torchrl_irl.rewards.networks import AIRLRewardNet

OBS, ACT = 3, 1
N_EXPERT, EXPERT_BS, AGENT_BS = 40, 16, 12
GAMMA = 0.9
ACTION_SPEC = Bounded(low=-2.0, high=2.0, shape=(ACT,))


def _transitions(batch: tuple[int, ...], shift: float, seed: int) -> TensorDict:
    g = torch.Generator().manual_seed(seed)
    return TensorDict(
        {
            "observation": torch.randn(*batch, OBS, generator=g) + shift,
            "action": (torch.rand(*batch, ACT, generator=g) * 1.6 - 0.8) + 0.8 * shift,
            # a stale log-probability from the collecting policy: AIRL must recompute it, never read it
            "action_log_prob": torch.full(batch, float("nan")),
            "next": {
                "observation": torch.randn(*batch, OBS, generator=g) + shift,
                "reward": torch.randn(*batch, 1, generator=g),
                "done": torch.zeros(*batch, 1, dtype=torch.bool),
                "terminated": torch.rand(*batch, 1, generator=g) < 0.1,
                "truncated": torch.zeros(*batch, 1, dtype=torch.bool),
            },
        },
        batch_size=batch,
    )


def airl_input() -> TensorDict:
    return TensorDict(expert=_transitions((N_EXPERT,), 1.0, 0), agent=_transitions((2, 15), -1.0, 1))


def _actor(in_key="observation"):
    torch.manual_seed(1)
    return make_actor(ACTION_SPEC, OBS, hidden_sizes=(16,), in_key=in_key)


def _reward_net(**kwargs):
    torch.manual_seed(0)
    return AIRLRewardNet(OBS, ACT, discount=GAMMA, g_hidden_sizes=(16,), h_hidden_sizes=(16,), **kwargs)


def _loss(reward=None, actor=None, **kwargs) -> AIRLDiscriminatorLoss:
    reward = reward if reward is not None else _reward_net()
    actor = actor if actor is not None else _actor()
    kwargs = {
        "expert_batch_size": EXPERT_BS,
        "agent_batch_size": AGENT_BS,
        "gradient_penalty_coeff": 1.0,
        "entropy_coeff": 0.01,
        "generator": torch.Generator().manual_seed(0),
        **kwargs,
    }
    return AIRLDiscriminatorLoss(reward, actor, **kwargs)


class TestAIRLDiscriminatorLoss(LossContract):
    def make_loss(self, **kwargs):
        return _loss(**kwargs)

    def make_input(self):
        return airl_input()

    def renamed_case(self):
        reward = _reward_net(observation_key=("obs", "raw"), action_key="act", out_key=("airl", "f"))
        actor = _actor(in_key=("obs", "raw"))
        loss = _loss(reward, actor)
        loss.set_keys(expert=("data", "expert"), agent="agent_batch", reward=("airl", "f"), action="act")
        td = airl_input()
        for side in ("expert", "agent"):
            td[side].rename_key_("observation", ("obs", "raw"))
            td[side].rename_key_(("next", "observation"), ("next", "obs", "raw"))
            td[side].rename_key_("action", "act")
        return loss, TensorDict({"data": {"expert": td["expert"]}, "agent_batch": td["agent"]})

    def expected_none_shape(self, key, td):
        if key == "loss_gradient_penalty":
            return torch.Size([min(EXPERT_BS, AGENT_BS)])
        return torch.Size([EXPERT_BS + AGENT_BS])

    def frozen_parameters(self, loss):
        return list(loss.actor_network.parameters())

    def extreme_cases(self):
        for scale in (100.0, -100.0):
            reward = _reward_net(state_only=True)
            with torch.no_grad():  # f ≈ ±100 · obs[0] with h ≡ 0
                for p in reward.parameters():
                    p.zero_()
                lin = reward.g.module.mlp[-1]
                lin.bias.fill_(scale)
            td = airl_input()
            yield _loss(reward), td


def _shaping_batch() -> TensorDict:
    # rows: (terminated, truncated) = (F, F), (T, F), (F, T)
    return TensorDict(
        {
            "observation": torch.tensor([[0.1, 0.2, 0.3], [0.4, -0.5, 0.6], [-0.7, 0.8, 0.9]]),
            "action": torch.tensor([[0.5], [-1.0], [1.5]]),
            "next": {
                "observation": torch.tensor([[1.0, 2.0, 3.0], [4.0, 5.0, 6.0], [-1.0, -2.0, -3.0]]),
                "terminated": torch.tensor([[False], [True], [False]]),
                "truncated": torch.tensor([[False], [False], [True]]),
            },
        },
        [3],
    )


def test_shaping_keeps_next_potential_on_truncation_and_zeroes_it_on_termination():
    net = _reward_net()
    td = _shaping_batch()
    out = net(td.clone())
    g = net.g(td.clone())["reward_g"]
    h = net.h.module(td["observation"])
    h_next = net.h.module(td["next", "observation"])
    assert (h_next.abs() > 1e-3).all()  # otherwise the test could not tell the cases apart
    expected = torch.stack([g[0] + GAMMA * h_next[0] - h[0], g[1] - h[1], g[2] + GAMMA * h_next[2] - h[2]])
    torch.testing.assert_close(out["reward_f"], expected)
    torch.testing.assert_close(out["reward_g"], g)
    torch.testing.assert_close(out["potential"], h)
    torch.testing.assert_close(out["next", "potential"], h_next)


def test_shaping_is_finite_when_the_terminal_potential_overflows():
    class Sum(nn.Module):
        def forward(self, x):
            return x.sum(-1, keepdim=True)

    net = _reward_net()
    net.h.module = Sum()
    td = _shaping_batch()
    td["next", "observation"][1] = float("inf")  # after a termination h(s') must not matter at all
    out = net(td)
    assert torch.isfinite(out["reward_f"]).all()


def test_state_only_g_ignores_the_action_and_missing_termination_flag_raises():
    net = _reward_net(state_only=True)
    assert "action" not in net.g.in_keys
    td = _shaping_batch()
    a = net.g(td.clone())["reward_g"]
    td["action"] = td["action"] + 10
    torch.testing.assert_close(net.g(td.clone())["reward_g"], a)
    del td["next", "terminated"]
    with pytest.raises(KeyError, match="terminated"):
        net(td)


def test_deterministic_policy_is_refused():
    reward = _reward_net()
    det = TensorDictModule(nn.Linear(OBS, ACT), in_keys=["observation"], out_keys=["action"])
    with pytest.raises(TypeError, match="deterministic"):
        AIRLDiscriminatorLoss(reward, det)
    for dist_cls, kwargs in ((Delta, {}), (TanhDelta, {"low": -2.0, "high": 2.0})):
        module = TensorDictModule(nn.Linear(OBS, ACT), in_keys=["observation"], out_keys=["param"])
        actor = ProbabilisticActor(
            module, in_keys=["param"], spec=ACTION_SPEC, distribution_class=dist_cls, distribution_kwargs=kwargs
        )
        with pytest.raises(TypeError, match=dist_cls.__name__):
            AIRLDiscriminatorLoss(reward, actor)


def test_logit_uses_the_current_policy_log_prob():
    actor = _actor()
    loss = _loss(actor=actor, expert_batch_size=None, agent_batch_size=None, gradient_penalty_coeff=0.0)
    td = airl_input()
    out = loss(td)
    lp, _ = policy_log_prob(actor, td["expert"])
    torch.testing.assert_close(out["expert_log_prob"], lp.mean())
    with torch.no_grad():  # the policy changes between discriminator steps: the logit follows
        for p in actor.parameters():
            p.add_(0.3)
    out2 = loss(td)
    lp2, _ = policy_log_prob(actor, td["expert"])
    torch.testing.assert_close(out2["expert_log_prob"], lp2.mean())
    assert not torch.allclose(out["loss_discriminator"], out2["loss_discriminator"])
    # logit = f − log π
    loss_none = _loss(
        actor=actor,
        expert_batch_size=None,
        agent_batch_size=None,
        gradient_penalty_coeff=0.0,
        entropy_coeff=0.0,
        reduction="none",
    )
    per_sample = loss_none(td)["loss_discriminator"][:N_EXPERT]
    f = loss_none.reward_network(td["expert"].clone())["reward_f"].squeeze(-1)
    expected = torch.nn.functional.softplus(-(f - lp2)) * (N_EXPERT + 30) / (2 * N_EXPERT)
    torch.testing.assert_close(per_sample, expected)


def test_expert_actions_on_the_tanh_bound_are_clamped_and_counted():
    td = airl_input()
    td["expert", "action"][: N_EXPERT // 2] = 2.0
    td["expert", "action"][N_EXPERT // 2 :] = -2.0
    out = _loss(expert_batch_size=None)(td)
    assert out["expert_clamped_fraction"] == 1.0
    assert out["agent_clamped_fraction"] == 0.0
    assert all(torch.isfinite(out[k]).all() for k in out.keys())


def test_policy_log_prob_discrete_index_actions():
    spec = Categorical(4)
    torch.manual_seed(0)
    actor = make_actor(spec, OBS, hidden_sizes=(8,))
    td = TensorDict({"observation": torch.randn(5, OBS), "action": torch.tensor([[0], [1], [2], [3], [1]])}, [5])
    lp, clamped = policy_log_prob(actor, td)
    assert lp.shape == (5,) and not clamped.any()
    logits = actor.module[0](td.clone())["logits"]
    torch.testing.assert_close(lp, logits.log_softmax(-1).gather(-1, td["action"]).squeeze(-1))


def test_short_training_on_poisoned_demos(demos):
    """Real Pendulum demos whose env reward is NaN: AIRL's discriminator training never sees it."""
    from torchrl_irl.envs import make_env

    demos["next", "reward"] = torch.full_like(demos["next", "reward"], float("nan"))
    actor = _actor()
    agent = make_env("Pendulum-v1", seed=1).rollout(64, actor)
    agent["next", "reward"] = torch.full_like(agent["next", "reward"], float("nan"))
    loss = _loss(actor=actor, expert_batch_size=32, agent_batch_size=32)
    optim = torch.optim.Adam(loss.parameters(), lr=1e-3)
    td = TensorDict(expert=demos, agent=agent)
    for _ in range(10):
        out = loss(td)
        assert all(torch.isfinite(out[k]).all() for k in out.keys())
        optim.zero_grad()
        total_loss(out).backward()
        optim.step()


def test_no_gradient_reaches_the_policy_through_collected_actions():
    from torchrl_irl.envs import make_env

    actor = _actor()
    agent = make_env("Pendulum-v1", seed=2).rollout(20, actor)  # outside no_grad: actions carry the actor's graph
    assert agent["action"].requires_grad
    loss = _loss(actor=actor, expert_batch_size=None, agent_batch_size=None)
    expert = make_env("Pendulum-v1", seed=3).rollout(20)
    total_loss(loss(TensorDict(expert=expert, agent=agent))).backward()
    assert all(p.grad is None for p in actor.parameters())
    assert all(p.grad is not None for p in loss.parameters())


def test_out_keys_match_the_output():
    loss = _loss()
    assert set(loss(airl_input()).keys()) == set(loss.out_keys)
    assert ("expert", "next", "terminated") in loss.in_keys
