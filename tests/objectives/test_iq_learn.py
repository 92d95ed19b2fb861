from __future__ import annotations

import pytest
import torch
from _loss_contract import LossContract, total_loss
from tensordict import TensorDict
from tensordict.nn import TensorDictModule
from torch import nn
from torchrl.data import Bounded, OneHot
from torchrl.modules import MLP, ValueOperator

from torchrl_irl.networks import make_actor, soft_q_policy
from torchrl_irl.objectives import IQLearnLoss
from torchrl_irl.tabular import FiniteMDP, soft_value_iteration

OBS, N_ACT = 4, 3
N_EXPERT, N_AGENT = 10, 6
GAMMA, ALPHA = 0.9, 0.5
CONT_SPEC = Bounded(low=-2.0, high=2.0, shape=(1,))
CRITIC_KEYS = ("loss_softq", "loss_value", "loss_chi2")


def _transitions(n: int, shift: float, seed: int, *, discrete: bool) -> TensorDict:
    g = torch.Generator().manual_seed(seed)
    if discrete:
        action = torch.nn.functional.one_hot(torch.randint(N_ACT, (n,), generator=g), N_ACT)
    else:
        action = torch.rand(n, 1, generator=g) * 3.6 - 1.8
    return TensorDict(
        {
            "observation": torch.randn(n, OBS, generator=g) + shift,
            "action": action,
            "next": {
                "observation": torch.randn(n, OBS, generator=g) + shift,
                "reward": torch.randn(n, 1, generator=g),
                "terminated": torch.rand(n, 1, generator=g) < 0.2,
                "truncated": torch.rand(n, 1, generator=g) < 0.2,
            },
        },
        [n],
    )


def _input(discrete: bool, online: bool = True) -> TensorDict:
    td = TensorDict(expert=_transitions(N_EXPERT, 1.0, 0, discrete=discrete))
    if online:
        td["agent"] = _transitions(N_AGENT, -1.0, 1, discrete=discrete)
    return td


def _qnet(in_key="observation", out_key="action_value"):
    torch.manual_seed(0)
    net = MLP(in_features=OBS, out_features=N_ACT, num_cells=[16])
    return TensorDictModule(net, in_keys=[in_key], out_keys=[out_key])


def _critic(in_key="observation", action_key="action"):
    torch.manual_seed(0)
    net = MLP(in_features=OBS + 1, out_features=1, num_cells=[16])
    return ValueOperator(net, in_keys=[in_key, action_key], out_keys=["state_action_value"])


def _actor(in_key="observation"):
    torch.manual_seed(1)
    return make_actor(CONT_SPEC, OBS, hidden_sizes=(16,), in_key=in_key)


def _rename(td: TensorDict) -> TensorDict:
    for side in ("expert", "agent"):
        td[side].rename_key_("observation", ("obs", "raw"))
        td[side].rename_key_(("next", "observation"), ("next", "obs", "raw"))
        td[side].rename_key_("action", "act")
        td[side].rename_key_(("next", "terminated"), ("next", "term"))
    return TensorDict({"data": {"expert": td["expert"]}, "agent_batch": td["agent"]})


class _IQContract(LossContract):
    optimisation_lr = 3e-3

    def expected_none_shape(self, key, td):
        return torch.Size([N_EXPERT + N_AGENT])


class TestIQLearnLossDiscrete(_IQContract):
    def make_loss(self, **kwargs):
        kwargs = {"gamma": GAMMA, "alpha": ALPHA, "value_loss": "value", "regularizer": "all", **kwargs}
        return IQLearnLoss(_qnet(), **kwargs)

    def make_input(self):
        return _input(discrete=True)

    def renamed_case(self):
        loss = IQLearnLoss(
            _qnet(("obs", "raw"), ("q", "all")), gamma=GAMMA, alpha=ALPHA, value_loss="value", regularizer="all"
        )
        loss.set_keys(
            expert=("data", "expert"),
            agent="agent_batch",
            action="act",
            terminated=("next", "term"),
            action_value=("q", "all"),
        )
        return loss, _rename(_input(discrete=True))

    def extreme_cases(self):
        for scale in (100.0, -100.0):
            qnet = _qnet()
            with torch.no_grad():
                for p in qnet.parameters():
                    p.zero_()
                qnet.module[-1].bias.copy_(torch.tensor([scale, -scale, 0.0]))
            yield IQLearnLoss(qnet, gamma=GAMMA, alpha=0.01, value_loss="value"), _input(discrete=True)


class TestIQLearnLossContinuous(_IQContract):
    def make_loss(self, **kwargs):
        kwargs = {"gamma": GAMMA, "alpha": ALPHA, "value_loss": "value", "regularizer": "all", **kwargs}
        loss = IQLearnLoss(_critic(), _actor(), **kwargs)
        torch.manual_seed(2)  # the actor's samples: same stream for the reference and the renamed case
        return loss

    def make_input(self):
        return _input(discrete=False)

    def renamed_case(self):
        loss = IQLearnLoss(
            _critic(("obs", "raw"), "act"),
            _actor(("obs", "raw")),
            gamma=GAMMA,
            alpha=ALPHA,
            value_loss="value",
            regularizer="all",
        )
        loss.set_keys(expert=("data", "expert"), agent="agent_batch", action="act", terminated=("next", "term"))
        torch.manual_seed(2)
        return loss, _rename(_input(discrete=False))


# ------------------------------------------------------------------------------------------------ the formula


def _hand_objective(loss: IQLearnLoss, td: TensorDict) -> dict[str, torch.Tensor]:
    """The authors' three terms, written with explicit expert/agent means (discrete, live network as target)."""
    qnet = loss.qvalue_network
    rows = torch.cat([td["expert"], td["agent"]], 0)
    with loss.qvalue_network_params.to_module(qnet):
        q_all = qnet(rows.select("observation").copy())["action_value"]
        q_next = qnet(rows["next"].select("observation").copy())["action_value"]
    q = q_all.gather(-1, rows["action"].argmax(-1, keepdim=True)).squeeze(-1)
    v = ALPHA * torch.logsumexp(q_all / ALPHA, -1)
    not_term = (~rows["next", "terminated"].reshape(-1)).float()
    y = GAMMA * not_term * ALPHA * torch.logsumexp(q_next / ALPHA, -1)
    r = q - y
    e = slice(0, N_EXPERT)
    return {
        "softq": -r[e].mean(),
        "value": (v - y).mean(),
        "value_expert": (v - y)[e].mean(),
        "v0": (1 - GAMMA) * v[e].mean(),
        "chi2_all": (r**2).mean() / (4 * 0.5),
        "chi2_expert": (r[e] ** 2).mean() / 2,
    }


@pytest.mark.parametrize("value_loss", ["value", "value_expert", "v0"])
@pytest.mark.parametrize("regularizer", ["expert", "all", "none"])
def test_objective_matches_hand_formula(value_loss, regularizer):
    loss = IQLearnLoss(
        _qnet(), gamma=GAMMA, alpha=ALPHA, value_loss=value_loss, regularizer=regularizer, use_target_network=False
    )
    td = _input(discrete=True)
    out = loss(td)
    ref = _hand_objective(loss, td)
    torch.testing.assert_close(out["loss_softq"], ref["softq"])
    torch.testing.assert_close(out["loss_value"], ref[value_loss])
    chi2 = ref.get(f"chi2_{regularizer}", torch.tensor(0.0))
    torch.testing.assert_close(out["loss_chi2"], chi2)


def test_target_network_gives_the_same_value_and_no_gradient_through_next_state():
    loss = IQLearnLoss(_qnet(), gamma=GAMMA, alpha=ALPHA, value_loss="value", regularizer="all")
    live = IQLearnLoss(
        _qnet(), gamma=GAMMA, alpha=ALPHA, value_loss="value", regularizer="all", use_target_network=False
    )
    td = _input(discrete=True)
    a, b = loss(td), live(td)  # the target starts as a copy: same numbers
    for key in CRITIC_KEYS:
        torch.testing.assert_close(a[key], b[key])
    assert all(not p.requires_grad for p in loss.target_qvalue_network_params.values(True, True))


def test_truncation_bootstraps_termination_does_not():
    loss = IQLearnLoss(_qnet(), gamma=GAMMA, alpha=ALPHA, use_target_network=False)
    td = _transitions(4, 0.0, 3, discrete=True)
    td["next", "terminated"] = torch.tensor([[False], [True], [False], [True]])
    td["next", "truncated"] = torch.tensor([[False], [False], [True], [True]])
    r = loss.recovered_reward(td)
    with torch.no_grad():
        q_all = loss.qvalue_network(td.select("observation").copy())["action_value"]
        v_next = ALPHA * torch.logsumexp(
            loss.qvalue_network(td["next"].select("observation").copy())["action_value"] / ALPHA, -1
        )
    q = q_all.gather(-1, td["action"].argmax(-1, keepdim=True)).squeeze(-1)
    expected = q - GAMMA * torch.tensor([1.0, 0.0, 1.0, 0.0]) * v_next
    torch.testing.assert_close(r, expected)
    flipped = td.clone()
    flipped["next", "truncated"] = ~flipped["next", "truncated"]
    torch.testing.assert_close(loss.recovered_reward(flipped), r)  # the truncation flag is never read


def test_index_and_one_hot_actions_agree():
    loss = IQLearnLoss(_qnet(), gamma=GAMMA, alpha=ALPHA)
    td = _input(discrete=True, online=False)
    idx = td.clone()
    idx["expert", "action"] = idx["expert", "action"].argmax(-1)
    torch.testing.assert_close(loss(td)["loss_softq"], loss(idx)["loss_softq"])


def test_offline_input_has_no_agent_diagnostics_and_value_is_expert_only():
    loss = IQLearnLoss(_qnet(), gamma=GAMMA, alpha=ALPHA, value_loss="value", use_target_network=False)
    off = _input(discrete=True, online=False)
    out = loss(off)
    assert "agent_reward" not in out.keys() and "agent_q" not in out.keys()
    expert_only = IQLearnLoss(_qnet(), gamma=GAMMA, alpha=ALPHA, value_loss="value_expert", use_target_network=False)
    torch.testing.assert_close(out["loss_value"], expert_only(off)["loss_value"])


def test_continuous_critic_and_actor_terms_touch_only_their_network():
    loss = IQLearnLoss(_critic(), _actor(), gamma=GAMMA, alpha=ALPHA, value_loss="value")
    td = _input(discrete=False)
    out = loss(td)
    critic = list(loss.qvalue_network_params.values(True, True))
    actor = list(loss.actor_network_params.values(True, True))
    grads = torch.autograd.grad(sum(out[k] for k in CRITIC_KEYS), critic + actor, allow_unused=True)
    assert any(g is not None and g.abs().sum() > 0 for g in grads[: len(critic)])
    assert all(g is None or g.abs().sum() == 0 for g in grads[len(critic) :]), "a critic term reached the actor"
    grads = torch.autograd.grad(out["loss_actor"], critic + actor, allow_unused=True)
    assert all(g is None or g.abs().sum() == 0 for g in grads[: len(critic)]), "the actor loss reached the critic"
    assert any(g is not None and g.abs().sum() > 0 for g in grads[len(critic) :])


def test_bc_term_is_the_expert_nll_on_expert_rows_and_reaches_only_the_actor():
    """``bc_coef`` adds ``-bc_coef · E_expert[log π(a_E|s)]`` (expert actions clamped off the tanh bounds, counted),
    on the expert rows only, to the actor's side; the critic's terms and the SAC actor loss are unchanged."""
    td = _input(discrete=False)
    td["expert", "action"][:2] = torch.tensor([[2.0], [-2.0]])  # on the bounds: clamped, log π finite
    plain = IQLearnLoss(_critic(), _actor(), gamma=GAMMA, alpha=ALPHA, value_loss="value", use_target_network=False)
    loss = IQLearnLoss(
        _critic(), _actor(), gamma=GAMMA, alpha=ALPHA, value_loss="value", use_target_network=False, bc_coef=3.0
    )
    torch.manual_seed(5)
    a = plain(td)
    torch.manual_seed(5)
    out = loss(td)
    assert "loss_bc" not in a.keys()
    for key in (*CRITIC_KEYS, "loss_actor"):
        torch.testing.assert_close(out[key], a[key])
    with loss.actor_network_params.to_module(loss.actor_network):
        dist = loss.actor_network.get_dist(td["expert"].select("observation").copy())
    margin = 1e-6 * 4.0
    expert_action = td["expert", "action"].clamp(-2.0 + margin, 2.0 - margin)
    expected = -3.0 * dist.log_prob(expert_action).mean()
    assert torch.isfinite(out["loss_bc"])
    torch.testing.assert_close(out["loss_bc"], expected)
    torch.testing.assert_close(out["clamped_fraction"], torch.tensor(2 / N_EXPERT))
    critic = list(loss.qvalue_network_params.values(True, True))
    actor = list(loss.actor_network_params.values(True, True))
    grads = torch.autograd.grad(out["loss_bc"], critic + actor, allow_unused=True)
    assert all(g is None or g.abs().sum() == 0 for g in grads[: len(critic)]), "the BC term reached the critic"
    assert any(g is not None and g.abs().sum() > 0 for g in grads[len(critic) :])
    per_row = IQLearnLoss(
        _critic(), _actor(), gamma=GAMMA, alpha=ALPHA, value_loss="value", bc_coef=3.0, reduction="none"
    )(td)["loss_bc"]
    assert per_row.shape == (N_EXPERT + N_AGENT,) and (per_row[N_EXPERT:] == 0).all()
    torch.testing.assert_close(per_row.mean(), expected)


def test_bad_options_and_missing_keys_raise():
    with pytest.raises(ValueError, match="value_loss"):
        IQLearnLoss(_qnet(), value_loss="values")
    with pytest.raises(ValueError, match="regularizer"):
        IQLearnLoss(_qnet(), regularizer="both")
    with pytest.raises(ValueError, match="alpha"):
        IQLearnLoss(_qnet(), alpha=0.0)
    with pytest.raises(ValueError, match="gamma"):
        IQLearnLoss(_qnet(), gamma=1.0)
    with pytest.raises(ValueError, match="bc_coef"):
        IQLearnLoss(_qnet(), bc_coef=1.0)  # discrete soft-Q: no actor to clone into
    with pytest.raises(ValueError, match="bc_coef"):
        IQLearnLoss(_critic(), _actor(), bc_coef=-1.0)
    det = TensorDictModule(nn.Linear(OBS, 1), in_keys=["observation"], out_keys=["action"])
    with pytest.raises(TypeError, match="deterministic"):
        IQLearnLoss(_critic(), det)
    loss = IQLearnLoss(_qnet())
    with pytest.raises(KeyError, match="expert"):
        loss(TensorDict(agent=_transitions(3, 0.0, 0, discrete=True)))
    td = _input(discrete=True)
    del td["expert", "next", "terminated"]
    with pytest.raises(KeyError, match="terminated"):
        loss(td)


def test_soft_q_policy_is_softmax_of_q_over_alpha():
    qnet = _qnet()
    policy = soft_q_policy(qnet, OneHot(N_ACT), alpha=ALPHA)
    obs = TensorDict(observation=torch.randn(5, OBS), batch_size=[5])
    with torch.no_grad():
        q = qnet(obs.clone())["action_value"]
        dist = policy.get_dist(obs.clone())
    torch.testing.assert_close(dist.logits, torch.log_softmax(q / ALPHA, -1))
    assert {id(p) for p in policy.parameters()} == {id(p) for p in qnet.parameters()}


# ------------------------------------------------------------------------------------------------ the reward identity


def _random_mdp(num_states: int, num_actions: int, seed: int) -> tuple[FiniteMDP, torch.Tensor]:
    g = torch.Generator().manual_seed(seed)
    p = torch.rand(num_states, num_actions, num_states, generator=g, dtype=torch.float64) ** 3
    p = p / p.sum(-1, keepdim=True)
    return FiniteMDP(p, features=torch.eye(num_states, dtype=torch.float64), horizon=None, discount=GAMMA), p


@pytest.mark.parametrize("alpha", [1.0, 0.3])
def test_recovered_reward_is_the_true_reward_on_a_tabular_mdp(alpha):
    """Inverse soft Bellman on the soft-optimal Q of a known reward gives that reward back, exactly.

    Soft value iteration at temperature 1 on ``r/α`` gives ``Q₁``; ``Q = α·Q₁`` then solves
    ``Q = r + γ P V`` with ``V = α logsumexp(Q/α)``. A table Q-network (one-hot states → Q) holds it; the
    library's ``recovered_reward`` on every transition ``(s, a, s')``, averaged over ``p(s'|s, a)``, must be
    ``r(s, a)`` (``E_{s'} r_Q = Q − γ P V = r``), and its argmax policy is the soft-optimal one.
    """
    s, a = 6, 3
    mdp, dense = _random_mdp(s, a, seed=0)
    reward = torch.randn(s, a, generator=torch.Generator().manual_seed(1), dtype=torch.float64)
    res = soft_value_iteration(mdp, reward / alpha, tol=1e-13)
    q1 = res.values[:, None] + res.log_policy  # log π = Q₁ − V₁
    q = alpha * q1
    table = nn.Linear(s, a, bias=False).double()
    with torch.no_grad():
        table.weight.copy_(q.T)
    qnet = TensorDictModule(table, in_keys=["observation"], out_keys=["action_value"])
    loss = IQLearnLoss(qnet, gamma=GAMMA, alpha=alpha)
    eye = torch.eye(s, dtype=torch.float64)
    ss, aa, nn_ = torch.meshgrid(torch.arange(s), torch.arange(a), torch.arange(s), indexing="ij")
    ss, aa, nn_ = ss.reshape(-1), aa.reshape(-1), nn_.reshape(-1)
    n = ss.numel()
    td = TensorDict(
        {
            "observation": eye[ss],
            "action": aa,
            "next": {"observation": eye[nn_], "terminated": torch.zeros(n, 1, dtype=torch.bool)},
        },
        [n],
    )
    r_hat = loss.recovered_reward(td).reshape(s, a, s)
    torch.testing.assert_close((dense * r_hat).sum(-1), reward, rtol=0, atol=1e-9)
    # a terminated transition has no future: r_Q = Q(s, a)
    td["next", "terminated"].fill_(True)
    torch.testing.assert_close(loss.recovered_reward(td).reshape(s, a, s)[..., 0], q, rtol=0, atol=1e-12)
    # the soft-Q policy of the table is the solver's soft-optimal policy
    policy = soft_q_policy(qnet, OneHot(a), alpha=alpha)
    with torch.no_grad():
        logits = policy.get_dist(TensorDict(observation=eye, batch_size=[s])).logits
    torch.testing.assert_close(torch.log_softmax(logits, -1), res.log_policy, rtol=0, atol=1e-9)


def test_objective_identifies_q_up_to_a_constant_and_chi2_fixes_it():
    """With ``regularizer="none"`` and ``value_loss="v0"``, IQ's objective is invariant to adding a constant c to Q
    (−E[c − γc] + (1−γ)c = 0): the recovered reward is identified up to the constant the theory allows, and the
    objective cannot tell ``Q`` from ``Q + c``. The χ² term removes that freedom: it is lowest at the shift that
    centres ``r_Q`` on the expert rows."""
    mdp, _ = _random_mdp(5, 2, seed=3)
    reward = torch.randn(5, 2, generator=torch.Generator().manual_seed(4), dtype=torch.float64)
    res = soft_value_iteration(mdp, reward, tol=1e-13)
    q = res.values[:, None] + res.log_policy
    eye = torch.eye(5, dtype=torch.float64)
    g = torch.Generator().manual_seed(5)
    ss = torch.randint(5, (64,), generator=g)
    aa = torch.randint(2, (64,), generator=g)
    nxt = torch.randint(5, (64,), generator=g)
    td = TensorDict(
        expert=TensorDict(
            {
                "observation": eye[ss],
                "action": aa,
                "next": {"observation": eye[nxt], "terminated": torch.zeros(64, 1, dtype=torch.bool)},
            },
            [64],
        )
    )

    def objective(shift: float, regularizer: str) -> torch.Tensor:
        table = nn.Linear(5, 2, bias=False).double()
        with torch.no_grad():
            table.weight.copy_((q + shift).T)
        loss = IQLearnLoss(
            TensorDictModule(table, in_keys=["observation"], out_keys=["action_value"]),
            gamma=GAMMA,
            alpha=1.0,
            value_loss="v0",
            regularizer=regularizer,
            use_target_network=False,
        )
        return total_loss(loss(td)).detach()

    base = objective(0.0, "none")
    for c in (-3.0, 1.0, 5.0):
        torch.testing.assert_close(objective(c, "none"), base, rtol=0, atol=1e-10)
    with torch.no_grad():
        mean_r = (q[ss, aa] - GAMMA * res.values[nxt]).mean()  # r_Q(Q + c) = r_Q(Q) + (1 − γ) c on every row
    c_ref = float(-mean_r / (1 - GAMMA))
    shifts = torch.linspace(c_ref - 20, c_ref + 20, 401, dtype=torch.float64)
    values = torch.stack([objective(float(c), "expert") for c in shifts])
    # J(c) = −E[r + (1−γ)c] + (1−γ)E[V + c] + E[(r + (1−γ)c)²] / (4·0.5): the first two cancel in c, the last is
    # lowest where E[r_Q(Q + c)] = 0, i.e. c* = −E[r_Q(Q)] / (1 − γ) (the grid's step is 0.1)
    c_star = float(shifts[values.argmin()])
    assert abs(c_star - c_ref) <= 0.051, (c_star, c_ref)
