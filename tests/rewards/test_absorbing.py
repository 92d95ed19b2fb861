"""AbsorbingState: counting, the closed-form corrections against padded occupancies, and the learned reward."""

from __future__ import annotations

import math

import pytest
import torch
import torch.nn.functional as F
from tensordict import TensorDict
from tensordict.nn import TensorDictModule

from torchrl_irl.data.demos import STEP_KEY
from torchrl_irl.rewards.absorbing import AbsorbingState
from torchrl_irl.rewards.transform import LearnedReward


def episodes(lengths, terminated, *, states=None) -> TensorDict:
    """Flat TED transitions of whole episodes; ``states`` gives each episode's per-step discrete observation."""
    rows = []
    for i, (n, term) in enumerate(zip(lengths, terminated, strict=True)):
        step = torch.arange(1, n + 1).unsqueeze(-1)
        obs = (states[i] if states is not None else torch.zeros(n, dtype=torch.long)).reshape(n, 1).float()
        rows.append(
            TensorDict(
                {
                    "observation": obs,
                    "action": torch.zeros(n, 1),
                    "action_log_prob": torch.zeros(n),
                    "next": {
                        "observation": obs.clone(),
                        "reward": torch.zeros(n, 1),
                        "terminated": (step == n) & term,
                        "truncated": (step == n) & (not term),
                        "done": step == n,
                        "step_count": step,
                    },
                },
                [n],
            )
        )
    return torch.cat(rows)


def test_absorbing_steps_terminations_only():
    state = AbsorbingState(10)
    td = episodes([3, 10, 4], [True, True, False])  # terminated early, terminated at H, truncated (time limit)
    steps = state.absorbing_steps(td)
    assert steps.dtype == torch.float64 and steps.shape == (17,)
    assert steps.tolist() == [0, 0, 7] + [0] * 10 + [0] * 4
    # Demo layout: the 0-based step index instead of step_count.
    demo = td.exclude(("next", "step_count"))
    demo[STEP_KEY] = td["next", "step_count"].squeeze(-1) - 1
    assert torch.equal(state.absorbing_steps(demo), steps)
    with pytest.raises(KeyError, match="episode length at each termination"):
        state.absorbing_steps(td.exclude(("next", "step_count")))
    with pytest.raises(KeyError, match="termination flag"):
        state.absorbing_steps(td.exclude(("next", "terminated")))


def test_fractions_pseudo_counts_and_decay():
    state = AbsorbingState(10, agent_decay=0.5)
    assert state.absorbing_logit == 0.0 and state.real_logit_offset == 0.0  # nothing observed: no correction
    state.observe_expert(episodes([10, 10], [False, False]))  # the expert never terminates
    state.observe_agent(episodes([2, 2], [True, True]))  # 4 real steps, 16 absorbing
    assert state.expert_fraction == pytest.approx(0.5 / 21)
    assert state.agent_fraction == pytest.approx(16.5 / 21)
    assert state.absorbing_logit == pytest.approx(math.log(0.5 / 16.5))
    assert state.real_logit_offset == pytest.approx(math.log(20.5 / 21) - math.log(4.5 / 21))
    state.observe_agent(episodes([10], [False]))  # one surviving episode; the old counts are halved
    assert float(state.agent_real) == pytest.approx(0.5 * 4 + 10)
    assert float(state.agent_absorbing) == pytest.approx(0.5 * 16)
    with pytest.raises(ValueError, match="horizon"):
        AbsorbingState(0)
    with pytest.raises(ValueError, match="agent_decay"):
        AbsorbingState(10, agent_decay=1.0)


def test_corrections_are_the_padded_occupancy_discriminator():
    """l(x) + real_logit_offset and absorbing_logit equal log ρ_E/ρ_A of the occupancies padded to H."""
    horizon, reps = 6, 2000  # many copies: the half pseudo-step is negligible
    spec_e = [(6, False, [0, 1, 1, 2, 2, 2]), (4, True, [0, 1, 2, 2])]
    spec_a = [(2, True, [0, 0]), (6, False, [0, 0, 1, 1, 2, 2]), (3, True, [0, 1, 0])]

    def build(spec):
        lengths = [n for n, _, _ in spec] * reps
        terms = [t for _, t, _ in spec] * reps
        states = [torch.tensor(s) for _, _, s in spec] * reps
        return episodes(lengths, terms, states=states)

    expert, agent = build(spec_e), build(spec_a)
    state = AbsorbingState(horizon)
    state.observe_expert(expert)
    state.observe_agent(agent)

    def occupancy(spec):  # padded to H: counts of each discrete state and of the absorbing state
        counts = torch.zeros(4, dtype=torch.float64)
        for n, term, s in spec:
            for x in s:
                counts[x] += 1
            if term:
                counts[3] += horizon - n
        return counts / counts.sum()

    rho_e, rho_a = occupancy(spec_e), occupancy(spec_a)
    q_e, q_a = rho_e[:3] / rho_e[:3].sum(), rho_a[:3] / rho_a[:3].sum()  # what a real-transition classifier sees
    real = torch.log(q_e) - torch.log(q_a) + state.real_logit_offset
    assert torch.allclose(real, torch.log(rho_e[:3]) - torch.log(rho_a[:3]), atol=1e-3)
    assert state.absorbing_logit == pytest.approx(float(torch.log(rho_e[3]) - torch.log(rho_a[3])), abs=1e-3)


class _ConstantLogit(torch.nn.Module):
    def __init__(self, value: float) -> None:
        super().__init__()
        self.value = value

    def forward(self, observation: torch.Tensor) -> torch.Tensor:
        return torch.full((*observation.shape[:-1], 1), self.value)


@pytest.mark.parametrize("form", ["gail", "log_d", "airl"])
def test_learned_reward_adds_offset_and_discounted_absorbing_tail(form):
    horizon, gamma = 10, 0.9
    net = TensorDictModule(
        _ConstantLogit(0.3),
        in_keys=["observation"],
        out_keys=["reward_f" if form == "airl" else "logits_expert_is_high"],
    )
    state = AbsorbingState(horizon, discount=gamma)
    state.observe_expert(episodes([10, 6], [False, True]))
    batch = episodes([3, 10], [True, False])  # a termination after 3 steps, then a time-limit truncation
    batch["action_log_prob"] = torch.full((13,), -0.7)
    state.observe_agent(batch)
    reward = LearnedReward(net, form=form, absorbing=state)(batch)["next", "reward"].squeeze(-1)

    def per_step(logit):
        return {"gail": F.softplus, "log_d": F.logsigmoid, "airl": lambda x: x}[form](torch.tensor(logit))

    real_logit = 0.3 + 0.7 + state.real_logit_offset if form == "airl" else 0.3 + state.real_logit_offset
    expected = torch.full((13,), float(per_step(real_logit)))
    tail = sum(gamma**k for k in range(1, horizon - 3 + 1))
    expected[2] += float(per_step(state.absorbing_logit)) * tail
    assert torch.allclose(reward, expected, atol=1e-5)
    plain = LearnedReward(net, form=form)(batch)["next", "reward"].squeeze(-1)
    base = 0.3 + 0.7 if form == "airl" else 0.3
    assert torch.allclose(plain, torch.full((13,), float(per_step(base))), atol=1e-6)


def test_normalisation_statistics_count_real_steps_only():
    net = TensorDictModule(lambda obs: obs, in_keys=["observation"], out_keys=["logits_expert_is_high"])
    gamma = 0.9
    state = AbsorbingState(10, discount=gamma)
    state.observe_expert(episodes([10], [False]))
    batch = episodes([2, 10], [True, False], states=[torch.tensor([1, 2]), torch.arange(10) - 4])
    state.observe_agent(batch)
    transform = LearnedReward(net, form="gail", normalize="scale", absorbing=state)
    reward = transform(batch)["next", "reward"].squeeze(-1).double()
    raw = F.softplus(batch["observation"].squeeze(-1).double() + state.real_logit_offset)
    assert float(transform.reward_count) == 12  # the 12 real steps, not the 8 absorbing ones
    assert float(transform.reward_mean) == pytest.approx(float(raw.mean()), rel=1e-5)
    assert float(transform.reward_var) == pytest.approx(float(raw.var(unbiased=False)), rel=1e-5)
    sigma = raw.std(unbiased=False)
    expected = raw / sigma
    tail = sum(gamma**k for k in range(1, 9))
    expected[1] += F.softplus(torch.tensor(state.absorbing_logit, dtype=torch.float64)) / sigma * tail
    assert torch.allclose(reward, expected, rtol=1e-5)


def test_survival_bias_removed():
    """AIRL with a sharp policy pays f − log π < 0 per step: without the absorbing state falling at once has the
    best return; with it the expert's survival wins, as the expert never falls."""
    horizon, gamma = 100, 0.99
    net = TensorDictModule(_ConstantLogit(0.0), in_keys=["observation"], out_keys=["reward_f"])
    state = AbsorbingState(horizon, discount=gamma)
    state.observe_expert(episodes([horizon] * 4, [False] * 4))
    fall, survive = episodes([5], [True]), episodes([horizon], [False])
    state.observe_agent(torch.cat([fall] * 8 + [survive]))  # the agent mostly falls
    for td in (fall, survive):
        td["action_log_prob"] = torch.full(td.shape, 2.0)  # log π = 2: a sharp policy, reward −2 per step

    def ret(transform, td):
        r = transform(td)["next", "reward"].squeeze(-1).double()
        return float((r * gamma ** torch.arange(r.numel())).sum())

    plain = LearnedReward(net, form="airl")
    assert ret(plain, fall) > ret(plain, survive)  # the bias: dying early is rewarded
    fixed = LearnedReward(net, form="airl", absorbing=state)
    assert ret(fixed, survive) > ret(fixed, fall)


def test_refusals_and_state_dict():
    net = TensorDictModule(_ConstantLogit(0.0), in_keys=["observation"], out_keys=["reward_f"])
    with pytest.raises(ValueError, match="form='f'.*not a logit"):
        LearnedReward(net, form="f", absorbing=AbsorbingState(10))
    with pytest.raises(TypeError, match="AbsorbingState"):
        LearnedReward(net, form="airl", absorbing=object())
    state = AbsorbingState(10)
    state.observe_expert(episodes([10], [False]))
    state.observe_agent(episodes([3], [True]))
    saved = LearnedReward(net, form="airl", absorbing=state).state_dict()
    assert float(saved["absorbing.agent_absorbing"]) == 7
    fresh = LearnedReward(net, form="airl", absorbing=AbsorbingState(10))
    fresh.load_state_dict(saved)
    assert fresh.absorbing.absorbing_logit == state.absorbing_logit
