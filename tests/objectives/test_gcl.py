"""Guided Cost Learning: cost loss contract, importance sampling, regularisers, cost network, trajectories, D_samp."""

from __future__ import annotations

import math

import pytest
import torch
from _loss_contract import LossContract, total_loss
from tensordict import TensorDict
from tensordict.nn import TensorDictModule
from torch import nn

from torchrl_irl.data.trajectories import TrajectoryAssembler, TrajectoryInfo, episodes_to_trajectories
from torchrl_irl.objectives.gcl import (
    GCLCostLoss,
    effective_sample_size,
    importance_weights,
    lcr_penalty,
    log_partition_estimate,
    mono_penalty,
    trajectory_cost,
)
from torchrl_irl.rewards.cost import GCL_REWARD_KEY, CostNetwork, CostReward
from torchrl_irl.rewards.inputs import NormalisedInputs
from torchrl_irl.rewards.transform import LearnedReward
from torchrl_irl.trainers.gcl_samples import SampleBank, trajectory_log_prob

OBS, ACT, H = 3, 1, 8
N_DEMO, N_SAMP = 4, 6


@pytest.fixture(autouse=True)
def _one_thread():
    # Small tensors: one intra-op thread is several times faster than two on a loaded machine.
    n = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(n)


def _trajectories(n: int, shift: float, seed: int, *, log_q: float, short: int = 0) -> TensorDict:
    """``n`` trajectories [n, H]; the last ``short`` of them end 3 steps early (mask false there)."""
    g = torch.Generator().manual_seed(seed)
    mask = torch.ones(n, H, dtype=torch.bool)
    if short:
        mask[-short:, H - 3 :] = False
    lq = log_q - torch.rand(n, 1, generator=g) * H / 2
    return TensorDict(
        {
            "observation": torch.randn(n, H, OBS, generator=g) + shift,
            "action": (torch.rand(n, H, ACT, generator=g) * 2 - 1) * 0.5 + 0.5 * shift,
            "mask": mask,
            "absorbing": torch.zeros(n, H, dtype=torch.bool),
            "log_q": lq.expand(n, H).clone(),
            "next": {"reward": torch.randn(n, H, 1, generator=g)},
        },
        batch_size=[n, H],
    )


def gcl_input() -> TensorDict:
    # demos: a peaked density (log q high); samples: broad (log q ≈ −H): the loss starts positive.
    return TensorDict(
        demo=_trajectories(N_DEMO, 1.0, 0, log_q=-1.0), samples=_trajectories(N_SAMP, -1.0, 1, log_q=-H, short=2)
    )


def _cost(**kwargs) -> CostNetwork:
    torch.manual_seed(0)
    return CostNetwork(OBS, ACT, hidden_sizes=(16,), **kwargs)


def _loss(cost=None, **kwargs) -> GCLCostLoss:
    cost = cost if cost is not None else _cost()
    kwargs = {"lcr_weight": 0.1, "mono_weight": 0.1, **kwargs}
    return GCLCostLoss(cost, **kwargs)


class TestGCLCostLoss(LossContract):
    optimisation_lr = 3e-3

    def make_loss(self, **kwargs):
        return _loss(**kwargs)

    def make_input(self):
        return gcl_input()

    def renamed_case(self):
        cost = _cost(observation_key=("obs", "raw"), out_key=("c", "value"))
        loss = _loss(cost)
        loss.set_keys(
            demo=("data", "demo"), samples="background", cost=("c", "value"), log_q=("q", "log"), mask="valid"
        )
        td = gcl_input()
        for side in ("demo", "samples"):
            td[side].rename_key_("observation", ("obs", "raw"))
            td[side].rename_key_("log_q", ("q", "log"))
            td[side].rename_key_("mask", "valid")
        return loss, TensorDict({"data": {"demo": td["demo"]}, "background": td["samples"]})

    def expected_none_shape(self, key, td):
        return torch.Size([N_DEMO])

    def extreme_cases(self):
        for scale in (100.0, -100.0):
            lin = nn.Linear(OBS + ACT, 1)
            with torch.no_grad():
                lin.weight.zero_()
                lin.weight[0, 0] = scale
                lin.bias.zero_()
            cost = TensorDictModule(_Cat(lin), in_keys=["observation", "action"], out_keys=["cost"])
            td = gcl_input()
            td["demo", "observation"][..., 0] = 1.0
            td["samples", "observation"][..., 0] = -1.0
            td["samples", "log_q"] = td["samples", "log_q"] * 1000  # log q(τ) down to ≈ −1e4
            yield GCLCostLoss(cost, lcr_weight=1.0, mono_weight=1.0), td


class _Cat(nn.Module):
    def __init__(self, net: nn.Module) -> None:
        super().__init__()
        self.net = net

    def forward(self, obs, act):
        return self.net(torch.cat([obs, act], -1))


class _ObsIsCost(nn.Module):
    def forward(self, obs):
        return obs[..., :1]


def _given_cost_module() -> TensorDictModule:
    """A cost network whose per-step cost is ``observation[..., 0]``: costs are set by the test."""
    return TensorDictModule(_ObsIsCost(), in_keys=["observation"], out_keys=["cost"])


def _with_costs(step_costs: torch.Tensor, log_q: torch.Tensor, mask: torch.Tensor | None = None) -> TensorDict:
    n, h = step_costs.shape
    obs = torch.zeros(n, h, OBS)
    obs[..., 0] = step_costs
    td = TensorDict({"observation": obs, "log_q": log_q.reshape(n, 1).expand(n, h).clone()}, batch_size=[n, h])
    if mask is not None:
        td["mask"] = mask
    return td


# --------------------------------------------------------------------------------------------------------------
# loss values, importance weights, errors
# --------------------------------------------------------------------------------------------------------------


def test_loss_matches_the_formula_with_demos_appended():
    g = torch.Generator().manual_seed(0)
    demo_c, samp_c = torch.randn(3, 5, generator=g), torch.randn(4, 5, generator=g) + 1
    demo_q, samp_q = torch.randn(3, generator=g) - 2, torch.randn(4, generator=g) - 5
    loss = GCLCostLoss(_given_cost_module())
    out = loss(TensorDict(demo=_with_costs(demo_c, demo_q), samples=_with_costs(samp_c, samp_q)))
    c_d, c_s = demo_c.sum(-1), samp_c.sum(-1)
    log_w = torch.cat([-c_s - samp_q, -c_d - demo_q])
    log_z = torch.log(torch.exp(log_w).mean())
    torch.testing.assert_close(out["log_partition"], log_z)
    torch.testing.assert_close(out["loss_ioc"], c_d.mean() + log_z)
    w = torch.exp(log_w) / torch.exp(log_w).sum()
    torch.testing.assert_close(out["demo_weight"], w[4:].sum())
    torch.testing.assert_close(out["ess"], w.sum() ** 2 / (w**2).sum())
    # without the demos in the background only the samples enter Z
    out = GCLCostLoss(_given_cost_module(), append_demos=False)(
        TensorDict(demo=_with_costs(demo_c, demo_q), samples=_with_costs(samp_c, samp_q))
    )
    torch.testing.assert_close(out["log_partition"], torch.log(torch.exp(-c_s - samp_q).mean()))
    assert out["demo_weight"] == 0


def test_gradient_is_demo_mean_minus_weighted_background():
    # d loss / d c(τ): +1/N on each demo, −w̃_j on each background trajectory (GCL's gradient).
    holder = _Holder(torch.tensor([1.0, 2.0, 0.5, 3.0]))  # one free cost per trajectory: 2 demos, 2 samples
    log_q = torch.tensor([-1.0, -2.0, -3.0, -0.5])
    loss = GCLCostLoss(TensorDictModule(holder, in_keys=["idx"], out_keys=["cost"]))
    td = TensorDict(
        demo=TensorDict({"idx": torch.tensor([[0], [1]]), "log_q": log_q[:2, None]}, [2, 1]),
        samples=TensorDict({"idx": torch.tensor([[2], [3]]), "log_q": log_q[2:, None]}, [2, 1]),
    )
    loss(td)["loss_ioc"].backward()
    costs = holder.costs.detach()
    w = importance_weights(torch.cat([costs[2:], costs[:2]]), torch.cat([log_q[2:], log_q[:2]]))
    expected = torch.tensor([0.5 - w[2], 0.5 - w[3], -w[0], -w[1]])
    torch.testing.assert_close(holder.costs.grad, expected)


class _Holder(nn.Module):
    """cost = a free parameter per trajectory (indexed by ``idx``)."""

    def __init__(self, costs: torch.Tensor) -> None:
        super().__init__()
        self.costs = nn.Parameter(costs)

    def forward(self, idx):
        return self.costs[idx.squeeze(-1)].reshape(*idx.shape, 1)


@pytest.mark.parametrize("scale", [1.0, 1e3, 1e5])
def test_importance_weights_are_finite_and_sum_to_one(scale):
    g = torch.Generator().manual_seed(1)
    costs, log_q = torch.randn(50, generator=g) * scale, torch.randn(50, generator=g) * scale
    w = importance_weights(costs, log_q)
    assert torch.isfinite(w).all() and (w >= 0).all()
    torch.testing.assert_close(w.sum(), torch.tensor(1.0))
    ess = effective_sample_size(-costs - log_q)
    assert torch.isfinite(ess) and 1 - 1e-5 <= float(ess) <= 50 + 1e-3
    # ... and the loss's diagnostics at the same scale
    out = GCLCostLoss(_given_cost_module())(
        TensorDict(demo=_with_costs(costs[:5, None], log_q[:5]), samples=_with_costs(costs[5:, None], log_q[5:]))
    )
    for key in out.keys():
        assert torch.isfinite(out[key]).all(), key
    assert 0 < float(out["ess_fraction"]) <= 1 + 1e-6


def test_effective_sample_size_limits():
    torch.testing.assert_close(effective_sample_size(torch.zeros(10)), torch.tensor(10.0))
    torch.testing.assert_close(effective_sample_size(torch.tensor([0.0, -1e4, -1e4])), torch.tensor(1.0))


def _two_step_problem():
    """3 actions, 2 steps, deterministic dynamics (s1 = a1): Z = Σ_{a1,a2} exp(−c0[a1] − c1[a1, a2])."""
    g = torch.Generator().manual_seed(0)
    c0, c1 = torch.rand(3, generator=g) * 2, torch.rand(3, 3, generator=g) * 2
    log_z = torch.logsumexp((-c0[:, None] - c1).reshape(-1), 0)
    return c0, c1, log_z


class _TabularCost(nn.Module):
    """c(s, a) from a table: state 0 is the start, state 1 + a1 after the first action."""

    def __init__(self, c0: torch.Tensor, c1: torch.Tensor) -> None:
        super().__init__()
        self.register_buffer("table", torch.cat([c0[None], c1]))  # [1 + 3, 3]

    def forward(self, state, action):
        return self.table[state.squeeze(-1), action.squeeze(-1)].unsqueeze(-1)


def _sample_two_step(policy0: torch.Tensor, policy1: torch.Tensor, m: int, seed: int) -> TensorDict:
    g = torch.Generator().manual_seed(seed)
    a1 = torch.multinomial(policy0, m, replacement=True, generator=g)
    a2 = torch.multinomial(policy1[a1], 1, generator=g).squeeze(-1)
    log_q = torch.log(policy0[a1]) + torch.log(policy1[a1, a2])
    state = torch.stack([torch.zeros_like(a1), 1 + a1], 1)
    return TensorDict(
        {
            "state": state[..., None],
            "action": torch.stack([a1, a2], 1)[..., None],
            "log_q": log_q[:, None].expand(m, 2).clone(),
        },
        [m, 2],
    )


def test_log_partition_matches_enumeration_on_a_tiny_problem():
    c0, c1, log_z = _two_step_problem()
    cost = TensorDictModule(_TabularCost(c0, c1), in_keys=["state", "action"], out_keys=["cost"])
    loss = GCLCostLoss(cost, append_demos=False)
    demo = _sample_two_step(torch.full((3,), 1 / 3), torch.full((3, 3), 1 / 3), 2, seed=99)

    # q = the exact MaxEnt distribution p(τ) = exp(−c(τ))/Z (soft-optimal policy): every sample gives log Z.
    v1 = torch.logsumexp(-c1, 1)  # soft value of each second state
    opt0 = torch.softmax(-c0 + v1, 0)
    opt1 = torch.softmax(-c1, 1)
    exact = loss(TensorDict(demo=demo, samples=_sample_two_step(opt0, opt1, 5, seed=0)))
    torch.testing.assert_close(exact["log_partition"], log_z, atol=1e-5, rtol=0)
    torch.testing.assert_close(exact["ess_fraction"], torch.tensor(1.0))

    # a known, non-optimal q: the importance-sampling estimate converges to log Z as M grows
    q0, q1 = (
        torch.tensor([0.5, 0.3, 0.2]),
        torch.softmax(torch.randn(3, 3, generator=torch.Generator().manual_seed(3)), 1),
    )
    errors = []
    for m in (30, 30_000):
        est = torch.stack(
            [
                loss(TensorDict(demo=demo, samples=_sample_two_step(q0, q1, m, seed=s)))["log_partition"]
                for s in range(4)
            ]
        )
        errors.append(float((est - log_z).abs().mean()))
    assert errors[1] < 0.02, errors
    assert errors[1] < errors[0], errors
    # the helper agrees with the loss
    samples = _sample_two_step(q0, q1, 100, seed=7)
    tc = c0[samples["action"][:, 0, 0]] + c1[samples["action"][:, 0, 0], samples["action"][:, 1, 0]]
    torch.testing.assert_close(
        log_partition_estimate(tc, samples["log_q"][:, 0]),
        loss(TensorDict(demo=demo, samples=samples))["log_partition"],
    )


def test_trajectory_cost_ignores_masked_steps_even_if_not_finite():
    c = torch.tensor([[1.0, 2.0, float("inf")], [1.0, 1.0, 1.0]])
    mask = torch.tensor([[True, True, False], [True, True, True]])
    torch.testing.assert_close(trajectory_cost(c, mask), torch.tensor([3.0, 3.0]))


def test_errors_name_the_problem():
    td = gcl_input()
    with pytest.raises(KeyError, match="append_demos"):
        _loss()(TensorDict(demo=td["demo"].exclude("log_q"), samples=td["samples"]))
    _loss(append_demos=False)(TensorDict(demo=td["demo"].exclude("log_q"), samples=td["samples"]))  # fine
    bad = td.clone()
    bad["samples", "log_q"][1] = float("-inf")
    with pytest.raises(ValueError, match="not finite"):
        _loss()(bad)
    varying = td.clone()
    varying["samples", "log_q"] = torch.randn(N_SAMP, H)
    with pytest.raises(ValueError, match="varies along the time"):
        _loss()(varying)
    with pytest.raises(ValueError, match="num_trajectories"):
        _loss()(TensorDict(demo=td["demo"][0], samples=td["samples"]))
    with pytest.raises(KeyError, match="under 'demo'"):
        _loss()(TensorDict(samples=td["samples"]))
    with pytest.raises(ValueError, match="lcr_weight"):
        _loss(lcr_weight=-1.0)
    with pytest.raises(ValueError, match="reduction"):
        _loss(reduction="avg")
    with pytest.raises(TypeError, match="cost_network"):
        GCLCostLoss(nn.Linear(3, 1))


# --------------------------------------------------------------------------------------------------------------
# regularisers
# --------------------------------------------------------------------------------------------------------------


def test_regularisers_match_hand_computed_values():
    c = torch.tensor([[1.0, 3.0, 2.0, 2.0, 5.0]])
    # Δc = [2, −1, 0, 3]; second differences [−3, 1, 3] → 9 + 1 + 9; max(0, Δc − 1) = [1, 0, 0, 2] → 1 + 4
    torch.testing.assert_close(lcr_penalty(c), torch.tensor([19.0]))
    torch.testing.assert_close(mono_penalty(c), torch.tensor([5.0]))
    torch.testing.assert_close(mono_penalty(c, offset=0.0), torch.tensor([4.0 + 9.0]))
    torch.testing.assert_close(mono_penalty(c, offset=-1.0), torch.tensor([9.0 + 0.0 + 1.0 + 16.0]))
    mask = torch.tensor([[True, True, True, True, False]])  # the last step is not part of τ
    torch.testing.assert_close(lcr_penalty(c, mask), torch.tensor([10.0]))
    torch.testing.assert_close(mono_penalty(c, mask), torch.tensor([1.0]))
    assert lcr_penalty(torch.ones(2, 2)).tolist() == [0.0, 0.0]


def test_loss_regularisers_are_weighted_and_skip_absorbing_steps():
    c = torch.tensor([[1.0, 3.0, 2.0, 2.0, 5.0], [0.0, 1.0, 2.0, 3.0, 4.0]])
    demo = _with_costs(c, torch.zeros(2))
    samples = _with_costs(torch.zeros(3, 5), torch.zeros(3))
    out = GCLCostLoss(_given_cost_module(), lcr_weight=0.5, mono_weight=2.0, reduction="none")(
        TensorDict(demo=demo, samples=samples)
    )
    torch.testing.assert_close(out["loss_lcr"], 0.5 * torch.tensor([19.0, 0.0]))
    torch.testing.assert_close(out["loss_mono"], 2.0 * torch.tensor([5.0, 0.0]))
    # absorbing padding after a termination counts in c(τ) but not in the regularisers
    demo["absorbing"] = torch.tensor([[False] * 4 + [True]] * 2)
    out = GCLCostLoss(_given_cost_module(), lcr_weight=1.0, mono_weight=1.0, reduction="none")(
        TensorDict(demo=demo, samples=samples)
    )
    torch.testing.assert_close(out["loss_lcr"], torch.tensor([10.0, 0.0]))
    torch.testing.assert_close(out["loss_mono"], torch.tensor([1.0, 0.0]))


# --------------------------------------------------------------------------------------------------------------
# cost network and the sampler's reward
# --------------------------------------------------------------------------------------------------------------


def test_cost_network_heads_and_absorbing_state():
    td = TensorDict({"observation": torch.randn(4, 6, OBS), "action": torch.randn(4, 6, ACT)}, [4, 6])
    quad = _cost(head="quadratic")
    assert (quad(td.copy())["cost"] >= 0).all()
    state_only = CostNetwork(OBS, inputs="state", hidden_sizes=(8,))
    assert state_only.in_keys == ["observation"]
    cost = _cost()
    with torch.no_grad():
        cost.absorbing_cost.fill_(7.0)
    td["absorbing"] = torch.zeros(4, 6, dtype=torch.bool)
    td["absorbing"][:, 4:] = True
    out = cost(td.copy())["cost"]
    assert (out[:, 4:] == 7.0).all() and (out[:, :4] != 7.0).all()
    with pytest.raises(ValueError, match="action_dim"):
        CostNetwork(OBS)
    with pytest.raises(KeyError, match="observation"):
        cost(TensorDict({"action": torch.zeros(2, 1)}, [2]))


def test_cost_reward_is_negative_cost_minus_entropy_and_prices_absorbing_steps():
    cost = _cost()
    with torch.no_grad():
        cost.absorbing_cost.fill_(2.0)
    n = 5
    td = TensorDict(
        {
            "observation": torch.randn(n, OBS),
            "action": torch.randn(n, ACT),
            "action_log_prob": torch.randn(n),
            "next": {
                "reward": torch.full((n, 1), float("nan")),  # the env reward is never read
                "terminated": torch.tensor([[False], [True], [False], [True], [False]]),
                "step_count": torch.tensor([[3], [4], [10], [10], [10]]),
            },
        },
        [n],
    )
    c = cost(td.select("observation", "action").copy())["cost"]
    view = CostReward(cost, entropy_weight=0.5, horizon=10, discount=0.9)
    out = LearnedReward(view, form="f", in_key=GCL_REWARD_KEY)(td)
    tail = torch.zeros(n, 1)
    tail[1] = sum(0.9**k for k in range(1, 7))  # terminated after 4 steps: 6 absorbing steps
    expected = -c - 0.5 * td["action_log_prob"].unsqueeze(-1) - 2.0 * tail
    torch.testing.assert_close(out["next", "reward"], expected)
    assert out["next", "env_reward"].isnan().all()
    with pytest.raises(KeyError, match="entropy_weight"):
        CostReward(cost, entropy_weight=1.0)(td.exclude("action_log_prob"))
    with pytest.raises(ValueError, match="entropy_weight"):
        CostReward(cost, entropy_weight=-1.0)


@pytest.mark.parametrize("normalize", ["standard", "scale"])
def test_normalised_cost_reward_shifts_absorbing_steps_like_real_steps(normalize):
    # A terminating transition pays for the absorbing steps that follow it; normalised, each of them is one step
    # ((r_abs − μ)/σ), and the tail is not counted in the statistics. Normalising the sum would shift the real
    # steps by −μ and not the absorbing ones: with μ > 0 ending the episode is paid μ/σ per absorbing step.
    cost = _cost()
    with torch.no_grad():
        cost.absorbing_cost.fill_(-0.5)
    n, horizon, gamma = 6, 10, 0.9
    td = TensorDict(
        {
            "observation": torch.randn(n, OBS),
            "action": torch.randn(n, ACT),
            "next": {
                "reward": torch.zeros(n, 1),
                "terminated": torch.tensor([[False], [True], [False], [False], [True], [False]]),
                "step_count": torch.tensor([[3], [2], [10], [5], [7], [1]]),
            },
        },
        [n],
    )
    with torch.no_grad():  # real-step rewards near +3: μ well above 0, as on CartPole
        [m for m in cost.net.modules() if isinstance(m, nn.Linear)][-1].bias.sub_(3.0)
    step = -cost(td.select("observation", "action").copy())["cost"].detach().double()
    assert step.mean() > 2
    view = CostReward(cost, horizon=horizon, discount=gamma)
    transform = LearnedReward(view, form="f", in_key=GCL_REWARD_KEY, normalize=normalize, clip=None)
    out = transform(td)["next", "reward"].double()
    mu, sigma = step.mean(), step.var(unbiased=False).sqrt()  # the real steps' statistics, the tail left out
    torch.testing.assert_close(transform.reward_mean, mu)
    torch.testing.assert_close(transform.reward_var.sqrt(), sigma)
    shift = mu if normalize == "standard" else 0.0
    tail = torch.zeros(n, 1, dtype=torch.float64)
    tail[1] = sum(gamma**k for k in range(1, horizon - 2 + 1))
    tail[4] = sum(gamma**k for k in range(1, horizon - 7 + 1))
    expected = (step - shift) / sigma + (0.5 - shift) / sigma * tail
    torch.testing.assert_close(out, expected, rtol=1e-5, atol=1e-5)
    # an exported reward reloads behind NormalisedInputs (raw observations): the tail is split off there too
    wrapped = NormalisedInputs(view, torch.zeros(OBS), torch.ones(OBS))
    again = LearnedReward(wrapped, form="f", in_key=GCL_REWARD_KEY, normalize=normalize)(td)["next", "reward"]
    torch.testing.assert_close(again.double(), expected, rtol=1e-5, atol=1e-5)
    # unnormalised, the view's own reward is what the transform writes (−c + r_abs·tail)
    raw = LearnedReward(view, form="f", in_key=GCL_REWARD_KEY)(td)["next", "reward"].double()
    torch.testing.assert_close(raw, step + 0.5 * tail, rtol=1e-5, atol=1e-5)
    with pytest.raises(ValueError, match="form='f'"):
        LearnedReward(view, form="gail")


# --------------------------------------------------------------------------------------------------------------
# trajectories and D_samp
# --------------------------------------------------------------------------------------------------------------


def _transitions(lengths: list[int], terminated_last: list[bool]) -> TensorDict:
    parts = []
    for ep, (length, term) in enumerate(zip(lengths, terminated_last, strict=True)):
        end = torch.zeros(length, 1, dtype=torch.bool)
        end[-1] = True
        parts.append(
            TensorDict(
                {
                    "observation": torch.randn(length, OBS),
                    "action": torch.rand(length, ACT) * 4 - 2,
                    "action_log_prob": -torch.rand(length),
                    "episode": torch.full((length,), ep),
                    "step": torch.arange(length),
                    "next": {"done": end, "terminated": end & term, "truncated": end & (not term)},
                },
                [length],
            )
        )
    return torch.cat(parts)


def test_episodes_to_trajectories_pads_terminations_and_refuses_early_truncation():
    td = _transitions([5, 8, 10], [True, False, False])
    traj, info = episodes_to_trajectories(td, 8, ["observation", "action"])
    assert traj.shape == (3, 8)
    assert info.length.tolist() == [5, 8, 8] and info.terminated.tolist() == [True, False, False]
    assert traj["absorbing"][0].tolist() == [False] * 5 + [True] * 3
    assert traj["mask"].all()  # absorbing steps are part of τ
    torch.testing.assert_close(traj["observation"][2], td["observation"][13:21])  # cut to the first H steps
    with pytest.raises(ValueError, match="truncated by a time limit before the horizon"):
        episodes_to_trajectories(_transitions([5], [False]), 8, ["observation"])


def test_assembler_carries_episodes_over_batch_boundaries():
    td = _transitions([6, 6], [False, True])  # env 0 runs episode 0 then episode 1
    batch = td.unsqueeze(0)  # [1 env, 12 steps]
    asm = TrajectoryAssembler(6, ["observation", "action"])
    assert asm.add(batch[:, :4]) is None and asm.num_partial == 1
    state = asm.state_dict()
    out, info = asm.add(batch[:, 4:9])
    assert out.shape == (1, 6) and info.spanning.tolist() == [True]
    torch.testing.assert_close(out["observation"][0], td["observation"][:6])
    torch.testing.assert_close(info.log_q, td["action_log_prob"][:6].sum().double().reshape(1))
    # a restored assembler emits the same trajectory
    other = TrajectoryAssembler(6, ["observation", "action"])
    other.load_state_dict(state)
    out2, _ = other.add(batch[:, 4:9])
    torch.testing.assert_close(out2["observation"], out["observation"])
    out, info = asm.add(batch[:, 9:])
    assert info.spanning.tolist() == [True] and info.terminated.tolist() == [True]


def _pendulum_actor(in_key: str = "observation"):
    from torchrl_irl.envs import make_env
    from torchrl_irl.networks import make_actor

    torch.manual_seed(0)
    return make_actor(
        make_env("Pendulum-v1").action_spec_unbatched,
        OBS,
        hidden_sizes=(8,),
        state_dependent_scale=False,
        in_key=in_key,
    )


def _bank_trajectories(n: int, seed: int) -> tuple[TensorDict, TrajectoryInfo]:
    g = torch.Generator().manual_seed(seed)
    td = TensorDict(
        {
            "observation": torch.randn(n, H, OBS, generator=g),
            "action": torch.rand(n, H, ACT, generator=g) * 4 - 2,
            "mask": torch.ones(n, H, dtype=torch.bool),
            "absorbing": torch.zeros(n, H, dtype=torch.bool),
        },
        [n, H],
    )
    td["action"][0, 0] = 2.0  # on the tanh bound: clamped, finite
    info = TrajectoryInfo(
        torch.full((n,), H),
        torch.zeros(n, dtype=torch.bool),
        torch.zeros(n, dtype=torch.float64),
        torch.zeros(n, dtype=torch.bool),
    )
    return td, info


def test_sample_bank_mixture_log_q_is_the_balance_heuristic():
    actor = _pendulum_actor()
    demos, _ = _bank_trajectories(3, 0)
    density = _pendulum_actor()
    with torch.no_grad():
        for p in density.parameters():
            p.add_(0.3)
    bank = SampleBank(actor, demos, demo_density=density, capacity=2)
    snapshots = []
    for k, n in enumerate((4, 2)):
        bank.register_policy()
        snapshots.append({key: v.clone() for key, v in actor.state_dict().items()})
        traj, info = _bank_trajectories(n, 10 + k)
        info.log_q = trajectory_log_prob(actor, traj)
        bank.extend(traj, info)
        with torch.no_grad():  # the RL step changes the sampler
            for p in actor.parameters():
                p.add_(0.2 * torch.randn_like(p))
    assert len(bank) == 6 and bank.counts.tolist() == [4, 2]  # storage grew from 2: every sample kept
    # direct computation: score everything under each snapshot
    probe = _pendulum_actor()
    everything = bank.trajectories()
    cols = []
    for state in snapshots:
        probe.load_state_dict(state)
        cols.append((trajectory_log_prob(probe, everything), trajectory_log_prob(probe, demos)))
    idx = torch.tensor([0, 5, 5])
    log_q_s, log_q_d = bank.background_log_q(idx, num_demos=2)
    b_s, b_d = 3, 2
    w_pol = torch.tensor([4 / 6, 2 / 6], dtype=torch.float64)

    def z(col_idx, which, dens):
        pol = sum(w_pol[k] * torch.exp(cols[k][which][col_idx]) for k in range(2))
        return torch.log(b_d / 5 * torch.exp(dens) + b_s / 5 * pol)

    torch.testing.assert_close(log_q_s, z(idx, 0, trajectory_log_prob(density, everything)[idx]))
    torch.testing.assert_close(log_q_d, z(slice(None), 1, trajectory_log_prob(density, demos)))
    assert torch.isfinite(log_q_s).all() and bank.clamped_actions > 0
    # "own": recorded densities for samples, d̂ for demos; without d̂: the sampler mixture for both
    own = SampleBank(actor, demos, proposal="own", demo_density=density)
    own.register_policy()
    traj, info = _bank_trajectories(2, 20)
    info.log_q = torch.tensor([-3.0, -4.0], dtype=torch.float64)
    own.extend(traj, info)
    log_q_s, log_q_d = own.background_log_q(torch.tensor([1, 0]), num_demos=2)
    assert log_q_s.tolist() == [-4.0, -3.0]
    torch.testing.assert_close(log_q_d, trajectory_log_prob(density, demos))
    plain = SampleBank(actor, demos)
    plain.register_policy()
    plain.extend(traj, info)
    log_q_s, log_q_d = plain.background_log_q(torch.tensor([1]), num_demos=2)
    torch.testing.assert_close(log_q_d, trajectory_log_prob(actor, demos))
    torch.testing.assert_close(log_q_s, trajectory_log_prob(actor, traj[1:]))


def test_sample_bank_state_dict_round_trip():
    actor = _pendulum_actor()
    demos, _ = _bank_trajectories(2, 0)
    bank = SampleBank(actor, demos, capacity=1)
    bank.register_policy()
    traj, info = _bank_trajectories(3, 1)
    bank.extend(traj, info)
    state = bank.state_dict()
    other = SampleBank(_pendulum_actor(), demos)
    other.load_state_dict(state)
    assert len(other) == 3 and other.num_policies == 1
    torch.testing.assert_close(other.trajectories()["observation"], bank.trajectories()["observation"])
    torch.testing.assert_close(other.table, bank.table)
    idx = torch.tensor([2, 0])
    for a, b in zip(other.background_log_q(idx, num_demos=1), bank.background_log_q(idx, num_demos=1), strict=True):
        torch.testing.assert_close(a, b)
    with pytest.raises(RuntimeError, match="register"):
        SampleBank(actor, demos).extend(traj, info)


# --------------------------------------------------------------------------------------------------------------
# learning (fast): the cost learns to tell expert episodes from random ones
# --------------------------------------------------------------------------------------------------------------


def test_cost_learns_to_rank_expert_episodes_above_random_ones():
    """Fast, weak learning check: Algorithm 2 against a fixed random sampler on Pendulum-v1.

    After 40 cost steps on 5 demos vs 16 random episodes (trajectories: their first 50 steps, the swing-up),
    every held-out expert episode has a higher learned return (−Σ c over all 200 steps) than every held-out
    random episode, and the learned reward correlates with the true one.
    (The full loop with policy updates is the slow test in tests/recipes/gcl/test_gcl_recipe.py.)
    """
    from torchrl_irl.data import available_experts, load_expert_demos, select_episodes
    from torchrl_irl.envs import NORM_KEY, ObsNormStats
    from torchrl_irl.metrics import collect_random_transitions, reward_fn_from_module, reward_recovery
    from torchrl_irl.trainers.gcl import GCLCostUpdate

    if "Pendulum-v1" not in available_experts():
        pytest.skip("Pendulum-v1 expert not shipped")
    torch.manual_seed(0)
    all_demos = load_expert_demos("Pendulum-v1")
    demos = select_episodes(all_demos, 5).exclude(("next", "reward"))
    heldout = all_demos[all_demos["episode"] >= 45]
    norm = ObsNormStats.from_observations(demos["observation"])
    for td in (demos, heldout):
        norm.apply(td)
    keys = [NORM_KEY, "action"]
    horizon = 50
    demo_traj, _ = episodes_to_trajectories(demos, horizon, keys)
    random_train = norm.apply(collect_random_transitions("Pendulum-v1", 16, seed=1))
    random_test = norm.apply(collect_random_transitions("Pendulum-v1", 5, seed=2))
    actor = _pendulum_actor(NORM_KEY)  # registered as q_1; with proposal="own" the recorded log q is used
    samp_traj, info = episodes_to_trajectories(random_train, horizon, keys)
    info.log_q = torch.full((samp_traj.shape[0],), horizon * -math.log(4.0), dtype=torch.float64)  # U[−2, 2]
    bank = SampleBank(actor, demo_traj, proposal="own")
    bank.register_policy()
    bank.extend(samp_traj, info)
    cost = CostNetwork(OBS, ACT, hidden_sizes=(32, 32), observation_key=NORM_KEY)
    loss = GCLCostLoss(cost, append_demos=False, lcr_weight=0.01)
    update = GCLCostUpdate(
        loss,
        torch.optim.Adam(loss.parameters(), lr=3e-3),
        bank,
        TrajectoryAssembler(horizon, keys),
        num_updates=40,
        demo_batch_size=5,
        sample_batch_size=16,
        generator=torch.Generator().manual_seed(0),
    )
    for _ in range(update.num_updates):
        total_loss(loss(update.background_batch())).backward()
        update.optimizer.step()
        update.optimizer.zero_grad()
    reward_fn = reward_fn_from_module(cost, "cost", transform=lambda c: -c)
    learned_expert = torch.stack([reward_fn(heldout[heldout["episode"] == e]).sum() for e in range(45, 50)])
    learned_random = torch.stack([reward_fn(random_test[random_test["episode"] == e]).sum() for e in range(5)])
    assert learned_expert.min() > learned_random.max(), (learned_expert, learned_random)
    recovery = reward_recovery(reward_fn, {"expert": heldout, "random": random_test})
    assert recovery["episode/spearman"] > 0.5 and recovery["all/pearson"] > 0.2, recovery
