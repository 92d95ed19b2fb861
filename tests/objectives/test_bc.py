from __future__ import annotations

import copy

import pytest
import torch
from tensordict import TensorDict
from tensordict.nn import TensorDictModule

from torchrl_irl.envs import make_env
from torchrl_irl.networks import make_actor
from torchrl_irl.objectives import BehaviorCloningLoss


@pytest.fixture(params=["Pendulum-v1", "CartPole-v1"])
def setup(request):
    torch.manual_seed(0)
    env = make_env(request.param, seed=0)
    obs_dim = env.observation_spec["observation"].shape[-1]
    actor = make_actor(env.action_spec, obs_dim, hidden_sizes=(16, 16))
    td = env.rollout(12)
    return actor, td.select("observation", "action")


def _total(out):
    return out["loss_bc"] + out["loss_entropy"] + out["loss_l2"]


def test_unknown_key_raises(setup):
    actor, _ = setup
    loss = BehaviorCloningLoss(actor)
    with pytest.raises(ValueError):
        loss.set_keys(not_a_key="x")


def test_renamed_nested_key_gives_same_output(setup):
    actor, td = setup
    torch.manual_seed(1)
    ref = BehaviorCloningLoss(actor, entropy_coeff=0.0)(td)
    loss = BehaviorCloningLoss(actor, entropy_coeff=0.0)
    loss.set_keys(action=("expert", "act"))
    renamed = td.clone()
    renamed.set(("expert", "act"), renamed.pop("action"))
    torch.manual_seed(1)
    out = loss(renamed)
    torch.testing.assert_close(out["loss_bc"], ref["loss_bc"])
    with pytest.raises(KeyError, match=r"expert action key .* is missing"):
        loss(td)


@pytest.mark.parametrize("reduction", ["none", "mean", "sum"])
def test_reduction(setup, reduction):
    actor, td = setup
    out = BehaviorCloningLoss(actor, reduction=reduction)(td)
    expected = (12,) if reduction == "none" else ()
    assert out["loss_bc"].shape == expected and out["loss_entropy"].shape == expected
    if reduction == "sum":
        mean = BehaviorCloningLoss(actor, reduction="mean", entropy_coeff=0)(td)["loss_bc"]
        summed = BehaviorCloningLoss(actor, reduction="sum", entropy_coeff=0)(td)["loss_bc"]
        torch.testing.assert_close(summed, mean * 12)


def test_input_not_mutated(setup):
    actor, td = setup
    before = td.clone()
    _total(BehaviorCloningLoss(actor, l2_coeff=1e-3)(td))
    assert (td == before).all() and set(td.keys(True)) == set(before.keys(True))


@pytest.mark.parametrize("loss_type", ["auto", "mse"])
def test_gradients_reach_only_the_policy(setup, loss_type):
    """The actor given to the loss gets a gradient; the expert whose output is the target gets none.

    The expert action is computed by a network with autograd on (as an expert relabelling a batch could): a
    loss that forgot to treat it as a constant would train the expert towards the learner.
    """
    actor, td = setup
    torch.manual_seed(2)
    expert = copy.deepcopy(actor)
    for p in expert.parameters():
        p.data.add_(0.5 * torch.randn_like(p))
    td = td.clone()
    if td["action"].is_floating_point():  # a discrete action index carries no gradient: only the actor is checked
        td["action"] = expert.get_dist(td.select("observation")).deterministic_sample
        assert td["action"].requires_grad
    loss = BehaviorCloningLoss(actor, loss_type=loss_type if td["action"].is_floating_point() else "auto")
    _total(loss(td)).backward()
    own = list(actor.parameters())
    assert {id(p) for p in loss.parameters()} == {id(p) for p in own}, "the loss trains a copy, not the actor"
    assert all(p.grad is not None and torch.isfinite(p.grad).all() for p in own)
    assert any(p.grad.abs().sum() > 0 for p in own)
    for name, p in expert.named_parameters():
        assert p.grad is None or p.grad.abs().sum() == 0, f"a gradient reached the expert's {name}"


def test_nll_finite_for_expert_actions_on_the_tanh_bound():
    env = make_env("Pendulum-v1")
    actor = make_actor(env.action_spec, 3, hidden_sizes=(16, 16))
    td = TensorDict(
        {"observation": torch.randn(6, 3), "action": torch.tensor([[2.0], [-2.0], [2.0], [0.0], [1.0], [-2.0]])}, [6]
    )
    out = BehaviorCloningLoss(actor)(td)
    assert torch.isfinite(out["loss_bc"])
    torch.testing.assert_close(out["clamped_fraction"], torch.tensor(4 / 6))


def test_mse_for_deterministic_policy():
    net = TensorDictModule(torch.nn.Linear(3, 1), in_keys=["observation"], out_keys=["action"])
    td = TensorDict({"observation": torch.randn(5, 3), "action": torch.randn(5, 1)}, [5])
    loss = BehaviorCloningLoss(net)
    out = loss(td)
    with torch.no_grad():
        expected = (net.module(td["observation"]) - td["action"]).pow(2).sum(-1).mean()
    torch.testing.assert_close(out["loss_bc"], expected)
    with pytest.raises(ValueError, match="needs a probabilistic actor"):
        BehaviorCloningLoss(net, loss_type="nll")


def test_bad_options_raise(setup):
    actor, _ = setup
    with pytest.raises(ValueError, match="loss_type"):
        BehaviorCloningLoss(actor, loss_type="huber")
    with pytest.raises(ValueError, match="reduction"):
        BehaviorCloningLoss(actor, reduction="avg")


def test_fitting_lowers_loss(setup):
    actor, td = setup
    loss = BehaviorCloningLoss(actor, entropy_coeff=0.0)
    opt = torch.optim.Adam(loss.parameters(), lr=3e-3)
    first = loss(td)["loss_bc"].item()
    for _ in range(100):
        out = loss(td)
        opt.zero_grad()
        _total(out).backward()
        opt.step()
    assert loss(td)["loss_bc"].item() < 0.75 * first
