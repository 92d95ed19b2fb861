"""Written-out gradients (trainers/backprop.py) against autograd, and the PPO / value-fit paths built on them against
TorchRL's ClipPPOLoss and the TensorDict value fit."""

from __future__ import annotations

import copy
import math

import pytest
import torch
from tensordict import TensorDict
from torch import nn
from torchrl.data import Bounded
from torchrl.modules import MLP
from torchrl.objectives import ClipPPOLoss
from torchrl.objectives.utils import distance_loss

from torchrl_irl.modules import TanhMLP
from torchrl_irl.networks import make_actor, make_value
from torchrl_irl.objectives.trpo import TRPOLoss
from torchrl_irl.trainers.backprop import (
    FlatGrads,
    FusedAdamStep,
    WrittenOutPPO,
    l2_value_grad,
    normalized_advantages,
)
from torchrl_irl.trainers.updates import PPOUpdate, TRPOUpdate

OBS, ACT = 17, 6  # HalfCheetah's shapes


@pytest.mark.parametrize("cells", [[], [8], [64, 64]])
def test_tanh_mlp_backward_is_autograd(cells):
    torch.manual_seed(0)
    net = MLP(in_features=5, out_features=3, num_cells=cells, activation_class=nn.Tanh)
    mlp = TanhMLP(net)
    x, grad_out = torch.randn(32, 5), torch.randn(32, 3)
    with torch.no_grad():
        out, inputs = mlp.forward(x)
    ref = net(x)
    torch.testing.assert_close(out, ref, rtol=0, atol=1e-6)
    ref.backward(grad_out)
    grads = [torch.empty_like(p) for p in mlp.parameters()]
    with torch.no_grad():
        mlp.backward(grad_out, inputs, grads)
    for g, p in zip(grads, mlp.parameters(), strict=True):
        torch.testing.assert_close(g, p.grad, rtol=1e-5, atol=1e-6)


def test_tanh_mlp_refuses_other_networks():
    relu = MLP(in_features=5, out_features=3, num_cells=[8], activation_class=nn.ReLU)
    assert "Linear, Tanh" in TanhMLP.unsupported(relu)
    assert "without bias" in TanhMLP.unsupported(nn.Sequential(nn.Linear(5, 3, bias=False)))
    hooked = MLP(in_features=5, out_features=3, num_cells=[8], activation_class=nn.Tanh)
    hooked[0].register_forward_hook(lambda *a: None)
    assert "hooks" in TanhMLP.unsupported(hooked)
    with pytest.raises(TypeError, match="TanhMLP: expected Linear, Tanh"):
        TanhMLP(relu)


def test_flat_grads_clip_is_clip_grad_norm():
    torch.manual_seed(0)
    params = [nn.Parameter(torch.randn(4, 3)), nn.Parameter(torch.randn(5))]
    flat = FlatGrads(params)
    assert all(p.grad.data_ptr() == v.data_ptr() for p, v in zip(params, flat.views, strict=True))
    for v in flat.views:
        v.copy_(torch.randn_like(v))
    ref = [v.clone() for v in flat.views]
    norm = flat.clip_norm_(0.1)
    ours = [v.clone() for v in flat.views]
    for p, g in zip(params, ref, strict=True):
        p.grad = g
    ref_norm = torch.nn.utils.clip_grad_norm_(params, 0.1)
    torch.testing.assert_close(norm, ref_norm)
    for a, p in zip(ours, params, strict=True):
        torch.testing.assert_close(a, p.grad)
    params[0].grad = None
    flat.install()
    assert params[0].grad is flat.views[0]


def test_l2_value_grad_is_distance_loss():
    torch.manual_seed(0)
    value, target = torch.randn(16, 1, requires_grad=True), torch.randn(16, 1)
    loss, grad = l2_value_grad(value.detach(), target, 0.5)
    ref = (0.5 * distance_loss(target, value, "l2")).mean()
    ref.backward()
    torch.testing.assert_close(loss, ref.detach())
    torch.testing.assert_close(grad, value.grad)


def _adam_pair(**kwargs):
    out = []
    for _ in range(2):
        torch.manual_seed(0)
        params = [nn.Parameter(torch.randn(8, 3)), nn.Parameter(torch.randn(3))]
        out.append((params, torch.optim.Adam(params, **kwargs)))
    return out


@pytest.mark.parametrize("weight_decay", [0.0, 0.01])
def test_fused_adam_step_is_adam_step_bitwise(weight_decay):
    (p_ref, opt_ref), (p_ours, opt_ours) = _adam_pair(lr=1e-2, fused=True, weight_decay=weight_decay)
    step = FusedAdamStep(opt_ours)
    g = torch.Generator().manual_seed(1)
    for i in range(6):
        grads = [torch.randn(p.shape, generator=g) for p in p_ref]
        for a, b, gr in zip(p_ref, p_ours, grads, strict=True):
            a.grad, b.grad = gr.clone(), gr.clone()
        opt_ref.step()
        step.step()
        if i == 2:  # a resume replaces the state tensors: refresh reads them again
            opt_ours.load_state_dict(copy.deepcopy(opt_ref.state_dict()))  # not shared with opt_ref
            step.refresh()
    for a, b in zip(p_ref, p_ours, strict=True):
        assert torch.equal(a, b)
    for a, b in zip(opt_ref.state.values(), opt_ours.state.values(), strict=True):
        assert all(torch.equal(a[k], b[k]) for k in ("exp_avg", "exp_avg_sq", "step"))


def test_fused_adam_is_torch_adam_step_for_step():
    """The recipes' fused Adam (PPO, and TRPO's value fit) against the default torch.optim.Adam: the same update."""
    (p_fused, opt_fused), (p_ref, opt_ref) = _adam_pair(lr=1e-2, fused=True)
    opt_ref = torch.optim.Adam(p_ref, lr=1e-2)
    g = torch.Generator().manual_seed(2)
    for _ in range(20):
        for a, b in zip(p_fused, p_ref, strict=True):
            a.grad = torch.randn(a.shape, generator=g)
            b.grad = a.grad.clone()
        opt_fused.step()
        opt_ref.step()
        for a, b in zip(p_fused, p_ref, strict=True):
            torch.testing.assert_close(a, b, rtol=1e-6, atol=1e-7)


def test_fused_adam_step_refuses_other_optimisers():
    params = [nn.Parameter(torch.randn(3))]
    assert "fused" in FusedAdamStep.unsupported(torch.optim.Adam(params, lr=1e-3))
    assert "amsgrad" in FusedAdamStep.unsupported(torch.optim.Adam(params, fused=True, amsgrad=True))
    assert "SGD" in FusedAdamStep.unsupported(torch.optim.SGD(params, lr=1e-3))
    with pytest.raises(TypeError, match="FusedAdamStep"):
        FusedAdamStep(torch.optim.Adam(params, lr=1e-3))


def test_fused_adam_step_is_off_on_an_unchecked_torch(monkeypatch):
    params = [nn.Parameter(torch.randn(3))]
    assert FusedAdamStep.unsupported(torch.optim.Adam(params, fused=True)) is None  # the installed torch is checked
    monkeypatch.setattr(torch, "__version__", "9.0.0")
    assert "torch 9.0.0" in FusedAdamStep.unsupported(torch.optim.Adam(params, fused=True))


def _nets(seed=0):
    torch.manual_seed(seed)
    spec = Bounded(-1.0, 1.0, shape=(ACT,))
    actor = make_actor(spec, OBS, hidden_sizes=(64, 64), activation="tanh", state_dependent_scale=False)
    critic = make_value(OBS, hidden_sizes=(64, 64))
    return actor, critic


def _batch(actor, n, seed=0, log_prob_noise=0.3):
    """Stored log-probs off the current policy by ``log_prob_noise`` so that about half the ratios are clipped."""
    g = torch.Generator().manual_seed(seed)
    obs = torch.randn(n, OBS, generator=g)
    with torch.no_grad():
        dist = actor.get_dist(TensorDict(observation=obs, batch_size=[n]))
        action = dist.sample()
        log_prob = dist.log_prob(action) + log_prob_noise * torch.randn(n, generator=g)
    return TensorDict(
        observation=obs,
        action=action,
        action_log_prob=log_prob,
        advantage=torch.randn(n, 1, generator=g),
        value_target=torch.randn(n, 1, generator=g),
        batch_size=[n],
    )


def _ppo(actor, critic, **kwargs):
    loss = ClipPPOLoss(
        actor, critic, clip_epsilon=0.2, entropy_bonus=False, critic_coeff=0.5, loss_critic_type="l2", **kwargs
    )
    return loss


@pytest.mark.parametrize("clamped_scale", [False, True])
def test_manual_ppo_gradient_is_clip_ppo_loss_gradient(clamped_scale):
    """One minibatch: the written-out gradient equals autograd through TorchRL's ClipPPOLoss.forward."""
    actor, critic = _nets()
    loss = _ppo(actor, critic, normalize_advantage=True)
    if clamped_scale:  # one action dimension's exp(log_std) below the scale's lower bound: no gradient there
        log_std = actor.module[0].module[1].state_independent_scale
        with torch.no_grad():
            log_std[0] = math.log(1e-6)
    update = PPOUpdate(loss, torch.optim.Adam(loss.parameters()), num_epochs=1, minibatch_size=64)
    assert update.manual, update.manual_reason
    td = _batch(actor, 64)
    out = loss(td)
    assert 0.2 < float(out["clip_fraction"]) < 0.8  # both branches of the clipped objective are exercised
    params = update.params
    ref = torch.autograd.grad(out["loss_objective"] + out["loss_critic"], params)
    data = WrittenOutPPO.prepare(update._fast_data(td))
    data["advantage"] = normalized_advantages(data["advantage"], 64)
    with torch.no_grad():
        total, diag = update._manual_minibatch(data, *loss._clip_bounds, loss.critic_coeff)
    torch.testing.assert_close(total, (out["loss_objective"] + out["loss_critic"]).detach(), rtol=1e-5, atol=1e-6)
    torch.testing.assert_close(diag[3], out["clip_fraction"])
    for p, r in zip(params, ref, strict=True):
        # float32 rounding of sums over the minibatch: relative to the tensor's largest entry (a 1e-4 scale makes
        # the log-prob's terms ~1e8 before they cancel)
        torch.testing.assert_close(p.grad, r, rtol=1e-4, atol=1e-5 * float(r.abs().max()))
    if clamped_scale:
        assert float(update._written.grad_log_std[0]) == 0.0


def test_manual_ppo_update_equals_clip_ppo_loss_update():
    """A whole PPOUpdate (3 epochs, minibatch 64, a smaller last minibatch, clipping, fused Adam): the written-out
    path ends at the parameters TorchRL's ClipPPOLoss on TensorDict minibatches reaches."""
    results = []
    for fast in (False, True):
        actor, critic = _nets(seed=3)
        loss = _ppo(actor, critic, normalize_advantage=True)
        update = PPOUpdate(
            loss,
            torch.optim.Adam(loss.parameters(), lr=3e-4, fused=True),
            num_epochs=3,
            minibatch_size=64,
            max_grad_norm=0.5,
            generator=torch.Generator().manual_seed(0),
            fast=fast,
        )
        assert update.manual is fast
        metrics = update(_batch(actor, 300, seed=1))
        results.append(([p.detach().clone() for p in loss.parameters()], metrics))
    (p_slow, m_slow), (p_fast, m_fast) = results
    for a, b in zip(p_slow, p_fast, strict=True):
        torch.testing.assert_close(a, b, rtol=1e-4, atol=1e-5)
    for key in ("policy/loss_objective", "policy/loss_critic", "policy/kl", "policy/clip_fraction", "policy/grad_norm"):
        assert m_fast[key] == pytest.approx(m_slow[key], rel=1e-4, abs=1e-6), key


def test_normalized_advantages_are_per_minibatch():
    adv = torch.randn(300, 1)
    ours = normalized_advantages(adv, 64)
    eps = torch.finfo(torch.float).resolution
    for chunk, got in zip(adv.split(64), ours.split(64), strict=True):
        torch.testing.assert_close(got, (chunk - chunk.mean()) / chunk.std().clamp_min(eps))


def test_manual_ppo_says_why_it_is_off():
    torch.manual_seed(0)
    spec = Bounded(-1.0, 1.0, shape=(ACT,))
    relu = make_actor(spec, OBS, hidden_sizes=(16,), activation="relu", state_dependent_scale=False)
    update = PPOUpdate(_ppo(relu, make_value(OBS, hidden_sizes=(16,))), None, num_epochs=1, minibatch_size=8)
    assert update.fast and not update.manual and "actor" in update.manual_reason
    actor, critic = _nets()
    off = PPOUpdate(_ppo(actor, critic), None, num_epochs=1, minibatch_size=8, manual_backward=False)
    assert off.fast and not off.manual and off.manual_reason == "manual_backward=False"


def test_manual_value_fit_equals_the_tensordict_value_fit():
    """TRPOUpdate's value fit: written-out gradients + the fused kernel vs loss_critic on TensorDict minibatches with
    torch.optim.Adam.step()."""
    results = []
    for manual in (False, True):
        actor, critic = _nets(seed=4)
        loss = TRPOLoss(actor, critic, max_kl=0.01)
        update = TRPOUpdate(
            loss,
            torch.optim.Adam(critic.parameters(), lr=1e-3, fused=True),
            critic_epochs=3,
            critic_minibatch_size=64,
            generator=torch.Generator().manual_seed(0),
            manual_backward=manual,
        )
        assert update.manual is manual, update.manual_reason
        batch = _batch(actor, 300, seed=2, log_prob_noise=0.0)
        metrics = update(batch)
        results.append(([p.detach().clone() for p in critic.parameters()], metrics))
    (p_slow, m_slow), (p_fast, m_fast) = results
    for a, b in zip(p_slow, p_fast, strict=True):
        torch.testing.assert_close(a, b, rtol=1e-4, atol=1e-5)
    assert m_fast["policy/loss_critic"] == pytest.approx(m_slow["policy/loss_critic"], rel=1e-4)
