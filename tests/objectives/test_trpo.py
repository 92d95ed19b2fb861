"""TRPO: numerical pieces (Fisher-vector product, conjugate gradient), the trust-region step, the loss contract
and a seeded learning test."""

from __future__ import annotations

import doctest
import re

import pytest
import torch
from _loss_contract import LossContract
from tensordict import TensorDict
from torch import nn
from torchrl.data import Bounded, OneHot
from torchrl.envs import ExplorationType, set_exploration_type

import torchrl_irl.objectives.trpo as trpo_module
from torchrl_irl.modules import TensorActor, analytic_kl
from torchrl_irl.networks import make_actor, make_value
from torchrl_irl.objectives.trpo import (
    GaussNewtonFisher,
    TRPOLoss,
    conjugate_gradient,
    fisher_vector_product,
    flat_grad,
)

OBS_DIM = 3


# --------------------------------------------------------------------------------------------------------------
# fixtures: tiny actors and synthetic on-policy batches (no env needed)
# --------------------------------------------------------------------------------------------------------------


def _actor(kind: str, *, obs_dim: int = OBS_DIM, hidden: tuple[int, ...] = (16,), bound: float = 2.0):
    if kind == "tanh_normal":
        spec = Bounded(-bound, bound, shape=(2,))
    elif kind == "categorical":
        spec = OneHot(3)
    else:
        raise ValueError(kind)
    return make_actor(spec, obs_dim, hidden_sizes=hidden, activation="tanh", state_dependent_scale=False)


def _batch(actor, n: int = 256, *, seed: int = 0) -> TensorDict:
    """An on-policy batch: sampled actions with their log-probs, and advantages that favour some actions."""
    g = torch.Generator().manual_seed(seed)
    td = TensorDict({"observation": torch.randn(n, OBS_DIM, generator=g)}, batch_size=[n])
    torch.manual_seed(seed)
    with torch.no_grad(), set_exploration_type(ExplorationType.RANDOM):
        actor(td)
    action = td["action"].float()
    # advantage correlated with the first action component (+ noise): a step that favours it helps
    td.set("advantage", action[..., :1] + 0.3 * torch.randn(n, 1, generator=g))
    td.set("value_target", torch.randn(n, 1, generator=g))
    td.set(("next", "reward"), torch.randn(n, 1, generator=g))  # present but never read (GAE consumed it)
    return td


def _loss(kind: str = "tanh_normal", **kwargs) -> tuple[TRPOLoss, nn.Module, nn.Module]:
    torch.manual_seed(0)
    actor = _actor(kind)
    critic = make_value(OBS_DIM, hidden_sizes=(16,))
    return TRPOLoss(actor, critic, **kwargs), actor, critic


def _param_net(actor) -> nn.Module:
    """The plain nn.Module inside the actor mapping observations to (loc, scale) or logits."""
    return actor.module[0].module


def _gauss_kl(loc0, scale0, loc1, scale1) -> torch.Tensor:
    """Closed-form KL(N0 || N1) for diagonal Gaussians, summed over the action dims (written out by hand)."""
    var0, var1 = scale0**2, scale1**2
    return (torch.log(scale1 / scale0) + (var0 + (loc0 - loc1) ** 2) / (2 * var1) - 0.5).sum(-1)


def _cat_kl(logits0, logits1) -> torch.Tensor:
    logp0, logp1 = logits0.log_softmax(-1), logits1.log_softmax(-1)
    return (logp0.exp() * (logp0 - logp1)).sum(-1)


def _independent_kl(kind, before, after) -> torch.Tensor:
    if kind == "tanh_normal":
        return _gauss_kl(*before, *after).mean()
    return _cat_kl(before, after).mean()


def _dist_params(kind, actor, obs):
    with torch.no_grad():
        out = _param_net(actor)(obs)
    return tuple(t.clone() for t in out) if kind == "tanh_normal" else out.clone()


def _bits(module: nn.Module) -> dict[str, torch.Tensor]:
    return {k: v.detach().clone().view(torch.int32) for k, v in module.state_dict().items()}


# --------------------------------------------------------------------------------------------------------------
# numerical helpers
# --------------------------------------------------------------------------------------------------------------


def test_flat_grad_order_and_unused_parameters():
    a = nn.Parameter(torch.tensor([1.0, 2.0]))
    b = nn.Parameter(torch.tensor([[3.0]]))
    unused = nn.Parameter(torch.zeros(2))
    g = flat_grad((a**2).sum() + 5 * b.sum(), [a, unused, b])
    assert torch.equal(g, torch.tensor([2.0, 4.0, 0.0, 0.0, 5.0]))
    assert a.grad is None and b.grad is None


def test_conjugate_gradient_solves_random_spd_system():
    g = torch.Generator().manual_seed(0)
    n = 20
    m = torch.randn(n, n, generator=g, dtype=torch.float64)
    A = m @ m.T + 0.5 * torch.eye(n, dtype=torch.float64)
    b = torch.randn(n, generator=g, dtype=torch.float64)
    res = conjugate_gradient(lambda v: A @ v, b, max_iters=3 * n, residual_tol=1e-24)
    x_ref = torch.linalg.solve(A, b)
    assert (res.solution - x_ref).abs().max() < 1e-6
    assert (A @ res.solution - b).norm() < 1e-6
    assert res.iterations <= 3 * n


def test_conjugate_gradient_stops_at_residual_tol():
    A = torch.diag(torch.tensor([1.0, 2.0, 3.0, 4.0], dtype=torch.float64))
    b = torch.ones(4, dtype=torch.float64)
    res = conjugate_gradient(lambda v: A @ v, b, max_iters=100, residual_tol=1e-20)
    assert res.iterations <= 5  # exact in n=4 steps, up to round-off
    assert res.residual_norm_sq <= 1e-20


@pytest.mark.parametrize("kind", ["tanh_normal", "categorical"])
def test_fisher_vector_product_equals_explicit_kl_hessian(kind):
    """F v from double back-prop == (Hessian of a hand-written mean KL, built entry by entry) @ v, float64."""
    torch.manual_seed(0)
    actor = _actor(kind, hidden=(3,), bound=1.0).double()
    critic = make_value(OBS_DIM, hidden_sizes=(3,)).double()
    loss = TRPOLoss(actor, critic)
    td = TensorDict({"observation": torch.randn(32, OBS_DIM, dtype=torch.float64)}, batch_size=[32])
    # move away from init so that the log-std and biases are not special
    with torch.no_grad():
        for p in loss.policy_parameters():
            p.add_(0.3 * torch.randn_like(p))

    # FVP as TRPOLoss computes it
    params = loss.policy_parameters()
    with torch.no_grad():
        old_dist = loss.get_dist(td.clone(False))
    kl = analytic_kl(old_dist, loss.get_dist(td.clone(False))).mean()
    kl_grad = flat_grad(kl, params, create_graph=True)
    n = sum(p.numel() for p in params)
    v = torch.randn(n, dtype=torch.float64)
    fvp = fisher_vector_product(kl_grad, params, v)

    # explicit Hessian of the hand-written KL as a function of the flat parameter vector
    net = _param_net(actor)
    name_of = {id(p): name for name, p in net.named_parameters()}
    names = [name_of[id(p)] for p in params]
    shapes = [p.shape for p in params]
    theta0 = torch.cat([p.detach().reshape(-1) for p in params])
    before = _dist_params(kind, actor, td["observation"])

    def mean_kl(theta):
        chunks = torch.split(theta, [s.numel() for s in shapes])
        new = {k: c.view(s) for k, c, s in zip(names, chunks, shapes, strict=True)}
        out = torch.func.functional_call(net, new, (td["observation"],))
        return _independent_kl(kind, before, out)

    H = torch.autograd.functional.hessian(mean_kl, theta0)
    assert H.shape == (n, n)
    assert torch.allclose(fvp, H @ v, atol=1e-10, rtol=1e-8)
    # damping adds lambda * v
    damped = fisher_vector_product(kl_grad, params, v, damping=0.1)
    assert torch.allclose(damped, H @ v + 0.1 * v, atol=1e-10, rtol=1e-8)


@pytest.mark.parametrize("clamped_scale", [False, True])
def test_gauss_newton_fisher_product_equals_double_backprop(clamped_scale):
    """The closed-form F v (TRPOLoss's default for a tanh-MLP Gaussian actor) == double back-propagation through the
    mean KL, float64; a log-std clamped at the scale's lower bound gets no curvature, as in autograd."""
    torch.manual_seed(0)
    actor = _actor("tanh_normal", hidden=(8, 8), bound=1.0).double()
    loss = TRPOLoss(actor, make_value(OBS_DIM, hidden_sizes=(3,)).double())
    assert loss._gauss_newton is not None and loss.fisher_reason is None
    params = loss.policy_parameters()
    with torch.no_grad():
        for p in params:
            p.add_(0.3 * torch.randn_like(p))
        if clamped_scale:
            actor.module[0].module[1].state_independent_scale[0] = -20.0  # exp(-20) < 1e-4
    td = TensorDict({"observation": torch.randn(4, 8, OBS_DIM, dtype=torch.float64)}, batch_size=[4, 8])
    with torch.no_grad():
        old_dist = loss.get_dist(td.clone(False))
    kl_grad = flat_grad(analytic_kl(old_dist, loss.get_dist(td.clone(False))).mean(), params, create_graph=True)
    fvp = loss._gauss_newton.products(td, damping=0.1)
    for seed in range(3):
        v = torch.randn(kl_grad.numel(), dtype=torch.float64, generator=torch.Generator().manual_seed(seed))
        ref = fisher_vector_product(kl_grad, params, v, damping=0.1)
        torch.testing.assert_close(fvp(v), ref, rtol=1e-10, atol=1e-12)
    if clamped_scale:
        v = torch.zeros_like(kl_grad)
        v[-2] = 1.0  # the clamped log-std entry (the log-std is the last parameter)
        assert fvp(v)[-2] == pytest.approx(0.1)  # damping only


def test_trpo_step_with_closed_form_fisher_equals_double_backprop():
    """A whole policy step, closed-form vs double back-propagation Fisher products: the same step (float32)."""
    out = []
    for fisher in ("auto", "double_backprop"):
        loss, actor, _ = _loss(fisher_product=fisher)
        assert (loss._gauss_newton is not None) is (fisher == "auto")
        info = loss.policy_step(_batch(actor))
        out.append((info, [p.detach().clone() for p in loss.policy_parameters()]))
    (info_a, p_a), (info_b, p_b) = out
    assert bool(info_a["step_accepted"]) and bool(info_b["step_accepted"])
    assert int(info_a["line_search_iterations"]) == int(info_b["line_search_iterations"])
    for a, b in zip(p_a, p_b, strict=True):
        torch.testing.assert_close(a, b, rtol=1e-4, atol=1e-6)


def test_closed_form_fisher_says_why_it_is_off():
    loss, _, _ = _loss("categorical")
    assert loss._gauss_newton is None and "TanhNormal" in loss.fisher_reason
    assert "AddStateIndependentNormalScale" in GaussNewtonFisher.unsupported(
        TensorActor(make_actor(Bounded(-1.0, 1.0, shape=(2,)), OBS_DIM, hidden_sizes=(4,), activation="tanh")),
        [],
    )
    with pytest.raises(ValueError, match="fisher_product"):
        _loss(fisher_product="exact")


def test_analytic_kl_of_tanh_normals_is_base_gaussian_kl():
    actor = _actor("tanh_normal")
    td = TensorDict({"observation": torch.randn(8, OBS_DIM)}, batch_size=[8])
    p = actor.get_dist(td.clone())
    with torch.no_grad():
        for q_param in actor.parameters():
            q_param.add_(0.1)
    q = actor.get_dist(td.clone())
    ref = _gauss_kl(p.root_dist.loc, p.root_dist.scale, q.root_dist.loc, q.root_dist.scale)
    assert torch.allclose(analytic_kl(p, q), ref, atol=1e-6)
    with pytest.raises(TypeError, match="same class"):
        analytic_kl(p, torch.distributions.Normal(0.0, 1.0))


# --------------------------------------------------------------------------------------------------------------
# the trust-region step
# --------------------------------------------------------------------------------------------------------------


@pytest.mark.parametrize("kind", ["tanh_normal", "categorical"])
@pytest.mark.parametrize("max_kl", [0.01, 0.001])
def test_policy_step_improves_surrogate_within_kl_bound(kind, max_kl):
    loss, actor, _ = _loss(kind, max_kl=max_kl)
    td = _batch(actor)
    before = _dist_params(kind, actor, td["observation"])
    info = loss.policy_step(td)
    after = _dist_params(kind, actor, td["observation"])
    measured_kl = _independent_kl(kind, before, after)
    assert bool(info["step_accepted"])
    assert 0 < measured_kl <= max_kl * (1 + 1e-4)
    assert torch.isclose(info["kl"], measured_kl.float(), rtol=1e-3, atol=1e-7)
    assert info["actual_improvement"] > 0
    assert 0 < info["step_fraction"] <= 1
    assert 1 <= info["line_search_iterations"] <= loss.backtrack_iters
    # the surrogate gain, measured independently with the new log-probs
    adv = td["advantage"].squeeze(-1)
    adv = (adv - adv.mean()) / adv.std(correction=0)
    new_log_prob = actor.get_dist(td.clone()).log_prob(td["action"]).detach()
    surrogate = ((new_log_prob - td["action_log_prob"]).exp() * adv).mean()
    assert torch.isclose(surrogate, info["surrogate"] + info["actual_improvement"], atol=1e-5)
    for name in ("kl", "expected_improvement", "actual_improvement", "cg_residual", "entropy", "grad_norm"):
        assert torch.isfinite(info[name]), name


def test_failed_line_search_restores_parameters_bitwise(monkeypatch):
    loss, actor, critic = _loss(backtrack_iters=4)
    td = _batch(actor)
    bits_actor, bits_critic = _bits(actor), _bits(critic)
    real_objective = loss._objective
    calls = {"n": 0}

    def never_improves(*args, **kwargs):
        objective, kl, entropy = real_objective(*args, **kwargs)
        calls["n"] += 1
        # first call: the surrogate at theta_old; afterwards every trial looks worse
        return (objective if calls["n"] == 1 else objective - 1.0), kl, entropy

    monkeypatch.setattr(loss, "_objective", never_improves)
    info = loss.policy_step(td)
    assert calls["n"] == 1 + 4
    assert not bool(info["step_accepted"])
    assert info["step_fraction"] == 0 and info["kl"] == 0 and info["actual_improvement"] == 0
    assert info["line_search_iterations"] == 4
    for k, v in _bits(actor).items():
        assert torch.equal(v, bits_actor[k]), k
    for k, v in _bits(critic).items():
        assert torch.equal(v, bits_critic[k]), k


def test_kl_violation_rejects_every_trial(monkeypatch):
    """The KL check is live: a KL reported above max_kl at every trial rejects the step and restores."""
    loss, actor, _ = _loss(backtrack_iters=3)
    td = _batch(actor)
    bits = _bits(actor)
    real_kl = trpo_module.analytic_kl
    state = {"line_search": False}

    def kl_too_big(p, q):
        kl = real_kl(p, q)
        return kl + 1.0 if state["line_search"] else kl

    real_assign = loss._assign

    def assign(*args, **kwargs):
        state["line_search"] = True
        return real_assign(*args, **kwargs)

    monkeypatch.setattr(trpo_module, "analytic_kl", kl_too_big)
    monkeypatch.setattr(loss, "_assign", assign)
    info = loss.policy_step(td)
    assert not bool(info["step_accepted"]) and info["line_search_iterations"] == 3
    assert all(torch.equal(v, bits[k]) for k, v in _bits(actor).items())


def test_non_finite_advantage_skips_step_and_keeps_parameters():
    loss, actor, _ = _loss()
    td = _batch(actor)
    td["advantage"][3] = float("nan")
    bits = _bits(actor)
    info = loss.policy_step(td)
    assert not bool(info["step_accepted"]) and info["line_search_iterations"] == 0
    assert all(torch.equal(v, bits[k]) for k, v in _bits(actor).items())


def test_one_sample_batch_does_not_divide_by_zero():
    loss, actor, _ = _loss()
    td = _batch(actor, n=1)
    out = loss(td)
    assert all(torch.isfinite(v).all() for v in out.values())
    info = loss.policy_step(td)
    assert all(torch.isfinite(v).all() for k, v in info.items() if k != "cg_residual")
    # constant advantages: normalised to zeros, the step is a no-op rather than a NaN
    td = _batch(actor, n=16)
    td["advantage"] = torch.full((16, 1), 3.0)
    bits = _bits(actor)
    info = loss.policy_step(td)
    assert not bool(info["step_accepted"])
    assert all(torch.equal(v, bits[k]) for k, v in _bits(actor).items())


def test_policy_step_writes_no_grad_and_leaves_critic_alone():
    loss, actor, critic = _loss()
    td = _batch(actor)
    bits_critic = _bits(critic)
    with torch.no_grad():  # a collection loop's no_grad does not stop the step
        info = loss.policy_step(td)
    assert bool(info["step_accepted"])
    assert all(p.grad is None for p in actor.parameters())
    assert all(p.grad is None for p in critic.parameters())
    assert all(torch.equal(v, bits_critic[k]) for k, v in _bits(critic).items())


# --------------------------------------------------------------------------------------------------------------
# loss contract
# --------------------------------------------------------------------------------------------------------------


class TestTRPOLoss(LossContract):
    """The shared loss contract (keys, nested keys, reduction, input not mutated, finite at extremes) + TRPO's."""

    def make_loss(self, **kwargs):
        return _loss(**kwargs)[0]

    def make_input(self):
        torch.manual_seed(0)
        return _batch(_actor("tanh_normal"), n=64).reshape(4, 16)  # a collector's [num_envs, T] shape

    def renamed_case(self):
        loss = self.make_loss()
        loss.set_keys(advantage=("nested", "adv"), sample_log_prob="behaviour_log_prob", value_target=("targets", "v"))
        td = self.make_input()
        td.rename_key_("advantage", ("nested", "adv"))
        td.rename_key_("action_log_prob", "behaviour_log_prob")
        td.rename_key_("value_target", ("targets", "v"))
        return loss, td

    def expected_none_shape(self, key, td):
        return td.batch_size

    def extreme_cases(self):
        # saturated policies: categorical logits ~ +-100, tanh-Gaussian means ~ +-100 (actions on the bounds)
        for kind in ("categorical", "tanh_normal"):
            loss, actor, _ = _loss(kind)
            with torch.no_grad():
                last = _param_net(actor)[0][-1] if kind == "tanh_normal" else _param_net(actor)[-1]
                last.weight.zero_()
                last.bias.copy_(100.0 * torch.sign(torch.randn_like(last.bias)))
            yield loss, _batch(actor, n=32)

    # -- TRPO-specific parts of the contract ----------------------------------------------------------------------

    def test_renamed_keys_give_same_policy_step(self):
        loss, td = self.renamed_case()
        ref_loss = self.make_loss()
        info_ref, info = ref_loss.policy_step(self.make_input()), loss.policy_step(td)
        for k in ("kl", "step_fraction", "actual_improvement"):
            assert torch.allclose(info_ref[k], info[k]), k
        for a, b in zip(ref_loss.policy_parameters(), loss.policy_parameters(), strict=True):
            assert torch.equal(a, b)
        with pytest.raises(KeyError, match="not found"):
            loss(self.make_input())  # the old names are no longer read

    def test_policy_step_and_critic_loss_do_not_mutate_input(self):
        loss = self.make_loss()
        td = self.make_input()
        before = td.clone()
        loss.loss_critic(td)
        loss.policy_step(td)
        assert set(td.keys(True, True)) == set(before.keys(True, True))
        for k in before.keys(True, True):
            assert torch.equal(td.get(k), before.get(k)), k

    def test_critic_loss_reaches_only_the_critic(self):
        loss, actor, critic = _loss()
        td = self.make_input()
        out = loss(td)
        out["loss_critic"].backward()
        assert all(p.grad is None for p in actor.parameters())
        assert all(p.grad is not None for p in critic.parameters())
        critic.zero_grad(set_to_none=True)
        out = loss(td)
        (out["loss_objective"] + out["loss_entropy"]).backward()
        assert all(p.grad is None for p in critic.parameters())
        assert any(p.grad is not None and p.grad.abs().sum() > 0 for p in actor.parameters())

    def test_policy_step_on_extreme_policies_is_finite(self):
        for loss, td in self.extreme_cases():
            info = loss.policy_step(td)
            assert all(torch.isfinite(v).all() for k, v in info.items() if k != "cg_residual")
            assert all(torch.isfinite(p).all() for p in loss.policy_parameters())

    def test_diagnostics_are_detached(self):
        out = self.make_loss()(self.make_input())
        for k in ("entropy", "kl_approx", "explained_variance"):
            assert not out[k].requires_grad
        assert out["kl_approx"].abs() < 1e-5  # on-policy: current policy == behaviour policy

    def test_constructor_rejects_bad_options(self):
        actor = _actor("tanh_normal")
        critic = make_value(OBS_DIM, hidden_sizes=(4,))
        for kwargs, name in [
            ({"max_kl": 0.0}, "max_kl"),
            ({"backtrack_coeff": 1.0}, "backtrack_coeff"),
            ({"cg_iters": 0}, "cg_iters"),
            ({"reduction": "max"}, "reduction"),
        ]:
            with pytest.raises(ValueError, match=name):
                TRPOLoss(actor, critic, **kwargs)
        with pytest.raises(TypeError):
            TRPOLoss(actor, critic, 0.01)  # options are keyword-only

    def test_shared_parameters_are_refused(self):
        actor = _actor("tanh_normal")
        critic = make_value(OBS_DIM, hidden_sizes=(16,))
        critic.module[0].weight = _param_net(actor)[0][0].weight
        with pytest.raises(ValueError, match="shares parameters"):
            TRPOLoss(actor, critic)

    def test_missing_advantage_names_key_and_fix(self):
        td = self.make_input().exclude("advantage")
        with pytest.raises(KeyError, match=re.escape("'advantage'") + ".*GAE"):
            self.make_loss().policy_step(td)


# --------------------------------------------------------------------------------------------------------------
# documentation and learning
# --------------------------------------------------------------------------------------------------------------


def test_docstring_examples_run():
    failures, _ = doctest.testmod(trpo_module, optionflags=doctest.ELLIPSIS)
    assert failures == 0
    # the hand-written Collector -> GAE -> TRPO loop in the module docstring
    code = trpo_module.__doc__.split("value fit)::", 1)[1].split("\nThe collector", 1)[0]
    code = "\n".join(line[4:] if line.startswith("    ") else line for line in code.splitlines())
    namespace: dict = {}
    exec(compile(code, "trpo-module-docstring", "exec"), namespace)
    assert bool(namespace["info"]["kl"] <= 0.01)


def _cartpole_trpo(total_frames: int, seed: int) -> tuple[float, float]:
    from torchrl.collectors import Collector
    from torchrl.objectives.value import GAE

    from torchrl_irl.envs import make_env
    from torchrl_irl.eval import evaluate

    torch.manual_seed(seed)
    env = make_env("CartPole-v1", seed=seed)
    eval_env = make_env("CartPole-v1", seed=seed + 1000)
    actor = make_actor(env.action_spec, 4, hidden_sizes=(64, 64), activation="tanh")
    critic = make_value(4, hidden_sizes=(64, 64))
    loss = TRPOLoss(actor, critic, max_kl=0.01)
    gae = GAE(gamma=0.99, lmbda=0.97, value_network=critic, average_gae=False)
    optim = torch.optim.Adam(critic.parameters(), lr=1e-3)
    before = evaluate(actor, eval_env, num_episodes=3, max_steps=500).mean_return
    collector = Collector(env, actor, frames_per_batch=1000, total_frames=total_frames)
    for batch in collector:
        with torch.no_grad():
            gae(batch)
        loss.policy_step(batch)
        for _ in range(5):
            for idx in torch.randperm(batch.numel()).split(64):
                optim.zero_grad()
                loss.loss_critic(batch[idx]).backward()
                optim.step()
    collector.shutdown()
    after = evaluate(actor, eval_env, num_episodes=3, max_steps=500).mean_return
    return before, after


def test_trpo_learns_cartpole_fast():
    """Seeded: 5 TRPO steps (5k frames) lift CartPole's deterministic return from < 50 to >= 150.

    Measured with this exact loop: seeds 0/1/2 reach 299/300/480 after 5k frames (392/174/292 after 4k), from
    9/30/37 before training; a uniformly random policy scores ~22.
    """
    before, after = _cartpole_trpo(5_000, seed=0)
    assert before < 50
    assert after >= 150, (before, after)


@pytest.mark.slow
def test_trpo_solves_cartpole():
    """Seeded: 30k frames reach a deterministic return >= 400 (max 500)."""
    _, after = _cartpole_trpo(30_000, seed=0)
    assert after >= 400
