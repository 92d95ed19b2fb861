from __future__ import annotations

import pytest
import torch
import torch.nn.functional as F
from _loss_contract import LossContract, total_loss
from tensordict import TensorDict
from tensordict.nn import TensorDictModule
from torch import nn

from torchrl_irl.objectives.gail import GAILDiscriminatorLoss, binary_entropy_from_logits, sample_uniform
from torchrl_irl.rewards.networks import make_discriminator

OBS, ACT = 3, 1
N_EXPERT, EXPERT_BS, AGENT_BS = 40, 16, 12


def _transitions(batch: tuple[int, ...], shift: float, seed: int) -> TensorDict:
    g = torch.Generator().manual_seed(seed)
    n = (*batch,)
    return TensorDict(
        {
            "observation": torch.randn(*n, OBS, generator=g) + shift,
            "action": (torch.rand(*n, ACT, generator=g) * 2 - 1) * 0.5 + 0.5 * shift,
            "next": {
                "observation": torch.randn(*n, OBS, generator=g) + shift,
                "reward": torch.randn(*n, 1, generator=g),
                "done": torch.zeros(*n, 1, dtype=torch.bool),
                "terminated": torch.zeros(*n, 1, dtype=torch.bool),
                "truncated": torch.zeros(*n, 1, dtype=torch.bool),
            },
        },
        batch_size=batch,
    )


def gail_input() -> TensorDict:
    # Agent batch shaped like a collector's [num_envs, T] output, to check flattening.
    return TensorDict(expert=_transitions((N_EXPERT,), 1.0, 0), agent=_transitions((2, 15), -1.0, 1))


def _loss(disc=None, **kwargs) -> GAILDiscriminatorLoss:
    torch.manual_seed(0)
    disc = disc if disc is not None else make_discriminator(OBS, ACT, hidden_sizes=(16,))
    kwargs = {
        "expert_batch_size": EXPERT_BS,
        "agent_batch_size": AGENT_BS,
        "gradient_penalty_coeff": 1.0,
        "entropy_coeff": 0.01,
        "generator": torch.Generator().manual_seed(0),
        **kwargs,
    }
    return GAILDiscriminatorLoss(disc, **kwargs)


class TestGAILDiscriminatorLoss(LossContract):
    def make_loss(self, **kwargs):
        return _loss(**kwargs)

    def make_input(self):
        return gail_input()

    def renamed_case(self):
        torch.manual_seed(0)
        disc = make_discriminator(OBS, ACT, hidden_sizes=(16,), observation_key=("obs", "raw"), out_key=("d", "l"))
        loss = _loss(disc)
        loss.set_keys(expert=("data", "expert"), agent="agent_batch", logits=("d", "l"))
        td = gail_input()
        for side in ("expert", "agent"):
            td[side].rename_key_("observation", ("obs", "raw"))
        td = TensorDict({"data": {"expert": td["expert"]}, "agent_batch": td["agent"]})
        return loss, td

    def expected_none_shape(self, key, td):
        if key == "loss_gradient_penalty":
            return torch.Size([min(EXPERT_BS, AGENT_BS)])
        return torch.Size([EXPERT_BS + AGENT_BS])

    def extreme_cases(self):
        for scale in (100.0, -100.0):  # confident and right, confident and wrong
            lin = nn.Linear(OBS + ACT, 1)
            with torch.no_grad():
                lin.weight.zero_()
                lin.weight[0, 0] = scale
                lin.bias.zero_()
            disc = TensorDictModule(_Cat(lin), in_keys=["observation", "action"], out_keys=["logits_expert_is_high"])
            td = gail_input()
            td["expert", "observation"][..., 0] = 1.0
            td["agent", "observation"][..., 0] = -1.0
            yield _loss(disc), td


class _Cat(nn.Module):
    def __init__(self, net: nn.Module) -> None:
        super().__init__()
        self.net = net

    def forward(self, obs, act):
        return self.net(torch.cat([obs, act], -1))


class _Recorder(nn.Module):
    """A linear discriminator that records the id (observation[..., 0]) of every row it sees."""

    def __init__(self) -> None:
        super().__init__()
        self.net = nn.Linear(OBS + ACT, 1)
        self.seen: list[torch.Tensor] = []

    def forward(self, obs, act):
        self.seen.append(obs[..., 0].detach().clone())
        return self.net(torch.cat([obs, act], -1))


def _id_batch(ids: torch.Tensor) -> TensorDict:
    n = ids.numel()
    obs = torch.zeros(n, OBS)
    obs[:, 0] = ids
    return TensorDict({"observation": obs, "action": torch.zeros(n, ACT)}, [n])


def test_expert_and_agent_rows_are_drawn_uniformly():
    rec = _Recorder()
    disc = TensorDictModule(rec, in_keys=["observation", "action"], out_keys=["logits_expert_is_high"])
    n_agent, n_expert, k, calls = 10, 20, 5, 200
    loss = GAILDiscriminatorLoss(
        disc, expert_batch_size=k, agent_batch_size=k, generator=torch.Generator().manual_seed(1)
    )
    td = TensorDict(
        expert=_id_batch(-1.0 - torch.arange(n_expert, dtype=torch.float32)),
        agent=_id_batch(100.0 + torch.arange(n_agent, dtype=torch.float32)),
    )
    for _ in range(calls):
        loss(td)
    for ids, n, offset in ((torch.stack(rec.seen)[:, k:], n_agent, 100), (-torch.stack(rec.seen)[:, :k], n_expert, 1)):
        idx = (ids - offset).long()
        assert all(row.unique().numel() == k for row in idx), "a row was drawn twice in one batch"
        counts = torch.bincount(idx.reshape(-1), minlength=n).float()
        expected = calls * k / n
        chi2 = ((counts - expected) ** 2 / expected).sum().item()
        # chi-square, n-1 degrees of freedom, p = 0.001: 27.9 (9 dof) / 43.8 (19 dof)
        assert chi2 < {10: 27.9, 20: 43.8}[n], (chi2, counts)


def test_sample_uniform_contract():
    td = TensorDict({"x": torch.arange(12).reshape(3, 4)}, [3, 4])
    assert sample_uniform(td, None).shape == (12,)
    g = torch.Generator().manual_seed(0)
    s = sample_uniform(td, 12, generator=g)
    assert sorted(s["x"].tolist()) == list(range(12))
    with pytest.raises(ValueError, match=r"13.*only 12"):
        sample_uniform(td, 13, name="expert")
    assert sample_uniform(td, 30, replacement=True, generator=g).shape == (30,)
    with pytest.raises(ValueError, match="empty"):
        sample_uniform(td[:0], 1)
    a = sample_uniform(td, 6, generator=torch.Generator().manual_seed(3))["x"]
    b = sample_uniform(td, 6, generator=torch.Generator().manual_seed(3))["x"]
    assert torch.equal(a, b)


def test_loss_is_class_balanced_bce_on_logits():
    loss = _loss(expert_batch_size=None, agent_batch_size=None, gradient_penalty_coeff=0.0, entropy_coeff=0.0)
    td = gail_input()
    out = loss(td)
    disc = loss.discriminator_network
    le = disc(td["expert"].select("observation", "action"))["logits_expert_is_high"].squeeze(-1)
    la = disc(td["agent"].reshape(-1).select("observation", "action"))["logits_expert_is_high"].squeeze(-1)
    expected = 0.5 * (F.softplus(-le).mean() + F.softplus(la).mean())
    torch.testing.assert_close(out["loss_discriminator"], expected)
    torch.testing.assert_close(out["expert_accuracy"], (le > 0).float().mean())
    torch.testing.assert_close(out["agent_accuracy"], (la < 0).float().mean())
    torch.testing.assert_close(out["expert_logit_mean"], le.mean())


def test_entropy_bonus_sign_and_value():
    logits = torch.tensor([-100.0, 0.0, 100.0])
    h = binary_entropy_from_logits(logits)
    torch.testing.assert_close(h[1], torch.log(torch.tensor(2.0)))
    assert torch.isfinite(h).all() and (h >= 0).all()
    out = _loss(gradient_penalty_coeff=0.0, entropy_coeff=0.5)(gail_input())
    assert out["loss_entropy"] <= 0  # a bonus: minimising the loss raises the entropy
    torch.testing.assert_close(out["loss_entropy"], -0.5 * out["discriminator_entropy"])


def test_gradient_penalty_one_coefficient_per_sample():
    rec = _Recorder()
    disc = TensorDictModule(rec, in_keys=["observation", "action"], out_keys=["logits_expert_is_high"])
    loss = GAILDiscriminatorLoss(disc, gradient_penalty_coeff=1.0, generator=torch.Generator().manual_seed(0))
    n = 64
    ones = TensorDict({"observation": torch.ones(n, OBS), "action": torch.ones(n, ACT)}, [n])
    td = TensorDict(expert=ones, agent=ones.apply(torch.neg))
    loss(td)
    mixed_obs = rec.seen[-1]  # x̂[..., 0] = 2α − 1
    assert mixed_obs.shape == (n,)
    assert (mixed_obs.abs() <= 1).all() and mixed_obs.unique().numel() == n  # one α per row, all different
    # A linear discriminator has the same input gradient everywhere: the penalty is (‖w‖ − 1)².
    w = rec.net.weight.detach()
    out = loss(td)
    torch.testing.assert_close(out["loss_gradient_penalty"], (w.norm() - 1) ** 2)


def test_gradient_penalty_interpolates_every_float_input_with_the_same_alpha():
    seen = {}

    class Probe(nn.Module):
        def __init__(self):
            super().__init__()
            self.net = nn.Linear(OBS + ACT, 1)

        def forward(self, obs, act):
            seen["obs"], seen["act"] = obs.detach(), act.detach()
            return self.net(torch.cat([obs, act], -1))

    disc = TensorDictModule(Probe(), in_keys=["observation", "action"], out_keys=["logits_expert_is_high"])
    loss = GAILDiscriminatorLoss(disc, gradient_penalty_coeff=1.0, generator=torch.Generator().manual_seed(0))
    n = 16
    ones = TensorDict({"observation": torch.ones(n, OBS), "action": torch.ones(n, ACT)}, [n])
    loss(TensorDict(expert=ones, agent=ones.apply(torch.neg)))
    torch.testing.assert_close(seen["obs"], seen["act"].expand(n, OBS))


def test_padding_mask_excludes_invalid_agent_rows():
    rec = _Recorder()
    disc = TensorDictModule(rec, in_keys=["observation", "action"], out_keys=["logits_expert_is_high"])
    loss = GAILDiscriminatorLoss(disc)
    agent = _id_batch(torch.arange(8, dtype=torch.float32)).reshape(2, 4)
    agent["collector", "mask"] = torch.tensor([[True, True, True, False], [True, False, False, False]])
    loss(TensorDict(expert=_id_batch(-torch.ones(3)), agent=agent))
    assert sorted(rec.seen[-1][3:].tolist()) == [0.0, 1.0, 2.0, 4.0]


def test_clear_errors():
    loss = _loss()
    td = gail_input()
    with pytest.raises(KeyError, match="agent"):
        loss(TensorDict(expert=td["expert"]))
    bad = gail_input()
    del bad["agent", "action"]
    with pytest.raises(KeyError, match="lack"):
        loss(bad)
    bad = gail_input()
    bad["agent", "action"] = torch.zeros(2, 15, 2)
    with pytest.raises(ValueError, match=r"'action'.*\(1,\).*\(2,\)"):
        loss(bad)
    bad = TensorDict(expert=td["expert"], agent=td["agent"].reshape(-1)[:5])
    with pytest.raises(ValueError, match=r"agent_batch_size.*12.*only 5"):
        loss(bad)
    with pytest.raises(ValueError, match="reduction"):
        _loss(reduction="avg")
    with pytest.raises(TypeError, match="TensorDictModule"):
        GAILDiscriminatorLoss(nn.Linear(3, 1))
    wrong = make_discriminator(OBS, ACT, out_key="d_logits")
    with pytest.raises(KeyError, match="d_logits"):
        _loss(wrong)(td)


def test_short_training_on_poisoned_demos(demos):
    """Real Pendulum demos whose env reward is NaN: GAIL's discriminator training never sees it."""
    from torchrl_irl.envs import make_env

    demos["next", "reward"] = torch.full_like(demos["next", "reward"], float("nan"))
    agent = make_env("Pendulum-v1", seed=1).rollout(64)
    agent["next", "reward"] = torch.full_like(agent["next", "reward"], float("nan"))
    loss = _loss(expert_batch_size=32, agent_batch_size=32)
    optim = torch.optim.Adam(loss.parameters(), lr=1e-3)
    td = TensorDict(expert=demos, agent=agent)
    for _ in range(10):
        out = loss(td)
        assert all(torch.isfinite(out[k]).all() for k in out.keys())
        optim.zero_grad()
        total_loss(out).backward()
        optim.step()


def test_out_keys_match_the_output():
    for kwargs in ({}, {"gradient_penalty_coeff": 0.0, "entropy_coeff": 0.0}):
        loss = _loss(**kwargs)
        assert set(loss(gail_input()).keys()) == set(loss.out_keys)
    assert ("agent", "observation") in _loss().in_keys


def test_gradient_penalty_leaves_the_absorbing_state_out():
    """DAC: absorbing rows are not paired, and the indicator (last feature) is not in the penalised norm.

    A linear discriminator ``w·[obs, indicator] + v·action``: the penalty is ``(‖w_obs, v‖ − 1)²``, whatever the
    indicator's weight, and an absorbing agent row never appears in a mixed input.
    """
    seen = []

    class Probe(nn.Module):
        def __init__(self):
            super().__init__()
            self.net = nn.Linear(OBS + 1 + ACT, 1)

        def forward(self, obs, act):
            seen.append(obs.detach())
            return self.net(torch.cat([obs, act], -1))

    disc = TensorDictModule(Probe(), in_keys=["observation_dac", "action"], out_keys=["logits_expert_is_high"])
    kwargs = {"gradient_penalty_coeff": 1.0, "generator": torch.Generator().manual_seed(0)}
    loss = GAILDiscriminatorLoss(disc, penalty_skip_key="absorbing", penalty_indicator_key="observation_dac", **kwargs)
    plain = GAILDiscriminatorLoss(disc, **kwargs)
    with torch.no_grad():
        disc.module.net.weight[0, OBS] = 50.0  # the indicator's weight: s_a may be priced far below any real state
    n = 8
    flag = torch.zeros(n, 1, dtype=torch.bool)
    expert = TensorDict(
        {"observation_dac": torch.cat([torch.ones(n, OBS), torch.zeros(n, 1)], -1), "action": torch.ones(n, ACT)},
        [n],
    )
    agent = expert.apply(torch.neg)
    expert["absorbing"], agent["absorbing"] = flag, flag.clone()
    agent["absorbing"][:3] = True
    agent["observation_dac"][:3] = torch.cat([torch.zeros(3, OBS), torch.ones(3, 1)], -1)
    td = TensorDict(expert=expert, agent=agent)
    w = disc.module.net.weight.detach()[0]
    real = torch.cat([w[:OBS], w[OBS + 1 :]])
    out = loss(td)
    torch.testing.assert_close(out["loss_gradient_penalty"], (real.norm() - 1) ** 2)
    assert (seen[-1][:, OBS] == 0).all() and seen[-1].shape[0] == n - 3  # 5 real agent rows paired, no s_a
    torch.testing.assert_close(plain(td)["loss_gradient_penalty"], (w.norm() - 1) ** 2)  # 50 in the norm
