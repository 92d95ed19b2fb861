"""MaxEnt / causal / Deep MaxEnt IRL: gradients, occupancy matching, learning, determinism, resume; metrics."""

from __future__ import annotations

import pytest
import torch

from torchrl_irl.tabular import (
    DeepReward,
    FiniteMDP,
    LinearReward,
    MaxEntIRL,
    ProjectionApprenticeship,
    binaryworld,
    demo_visitation,
    expected_value_difference,
    gridworld,
    maxent_gradient,
    objectworld,
    reward_correlation,
    sample_trajectories,
    soft_value_iteration,
    state_action_visitation,
    uniform_policy,
    value_iteration,
)

pytestmark = pytest.mark.usefixtures("one_thread")


def expert_demos(mdp: FiniteMDP, n: int, seed: int = 0):
    expert = value_iteration(mdp, mdp.reward).policy
    return sample_trajectories(mdp, expert, n, generator=torch.Generator().manual_seed(seed))


def finite_difference(fn, x: torch.Tensor, eps: float = 1e-6) -> torch.Tensor:
    grad = torch.zeros_like(x)
    for i in range(x.numel()):
        e = torch.zeros_like(x).view(-1)
        e[i] = eps
        e = e.view_as(x)
        grad.view(-1)[i] = (fn(x + e) - fn(x - e)) / (2 * eps)
    return grad


class TestGradient:
    @pytest.mark.parametrize("variant", ["maxent", "causal"])
    @pytest.mark.parametrize("start", ["mdp", "demos"])
    def test_linear_gradient_matches_finite_differences(self, variant, start):
        """dJ/dtheta = Phi^T (D_D - D_theta) against central differences of J (Ziebart 2008 / 2010)."""
        mdp = objectworld(5, horizon=6, features="discrete", max_distance=3, seed=1)
        demos = expert_demos(mdp, 4)
        d_demo = demo_visitation(mdp, demos)
        q = demos.start_distribution(mdp) if start == "demos" else None
        theta = 0.3 * torch.randn(mdp.feature_dim, generator=torch.Generator().manual_seed(0), dtype=torch.float64)

        def objective(th):
            return maxent_gradient(mdp, mdp.features @ th, d_demo, variant=variant, start_distribution=q).objective

        out = maxent_gradient(mdp, mdp.features @ theta, d_demo, variant=variant, start_distribution=q)
        analytic = mdp.features.T @ out.reward_gradient
        torch.testing.assert_close(analytic, finite_difference(objective, theta), atol=1e-6, rtol=1e-6)

    def test_state_action_reward_gradient(self):
        mdp = gridworld(3, wind=0.3, horizon=4)
        feats = torch.randn(9, 5, 3, generator=torch.Generator().manual_seed(0), dtype=torch.float64)
        mdp = FiniteMDP(successors=mdp.successors, successor_probs=mdp.successor_probs, features=feats, horizon=4)
        d_demo = state_action_visitation(mdp, uniform_policy(mdp))
        theta = torch.randn(3, generator=torch.Generator().manual_seed(1), dtype=torch.float64)

        def objective(th):
            return maxent_gradient(mdp, mdp.features @ th, d_demo, variant="causal").objective

        out = maxent_gradient(mdp, mdp.features @ theta, d_demo, variant="causal")
        analytic = torch.einsum("sa,sad->d", out.reward_gradient, mdp.features)
        torch.testing.assert_close(analytic, finite_difference(objective, theta), atol=1e-6, rtol=1e-6)

    def test_deep_gradient_is_backpropagated_visitation_gap(self):
        """Wulfmeier et al. 2016: (mu_D - E[mu]) back-propagated through the network = dJ/dparams."""
        mdp = binaryworld(4, horizon=5, seed=0)
        demos = expert_demos(mdp, 8)
        torch.manual_seed(0)
        net = DeepReward.for_mdp(mdp, hidden_sizes=(6,), activation=torch.nn.Tanh)
        learner = MaxEntIRL(mdp, net, variant="causal", optimizer="sgd", lr=0.0)
        stats = demo_visitation(mdp, demos)
        learner.step(stats)  # lr 0: fills .grad = -dJ/dparams, parameters unchanged
        weight = net.net[0].weight

        def objective(w):
            with torch.no_grad():
                old = weight.clone()
                weight.copy_(w)
                r = net(mdp.features)
                weight.copy_(old)
            return maxent_gradient(mdp, r, stats, variant="causal").objective

        fd = finite_difference(objective, weight.detach().clone())
        torch.testing.assert_close(-weight.grad, fd, atol=1e-6, rtol=1e-5)


def test_learned_occupancy_matches_expert_within_1e3():
    """Causal MaxEnt with state features recovers a soft-optimal expert's occupancy to 1e-3 (checklist 9)."""
    mdp = gridworld(3, wind=0.2, horizon=6)
    true_reward = torch.randn(9, generator=torch.Generator().manual_seed(0), dtype=torch.float64)
    expert = soft_value_iteration(mdp, true_reward).policy
    d_expert = state_action_visitation(mdp, expert)
    learner = MaxEntIRL(mdp, LinearReward(9), variant="causal", lr=0.1)
    result = learner.fit(d_expert, num_iterations=400)
    d_learned = state_action_visitation(mdp, result.policy)
    occupancy_gap = (d_learned.sum(-1) - d_expert.sum(-1)).abs().max() / mdp.horizon
    assert occupancy_gap < 1e-3
    # the per-step state-action occupancy, not only the time-aggregated one, is recovered here
    assert (d_learned - d_expert).abs().max() / mdp.horizon < 1e-3
    assert result.history["grad_norm"][-1] < result.history["grad_norm"][0] * 1e-2


def test_evd_falls_with_more_demos_on_objectworld():
    """Linear MaxEnt (Ziebart 2008) on 10x10 objectworlds, discrete features, 3 seeds: 2 vs 128 demos."""
    evd = {2: [], 128: []}
    for seed in range(3):
        mdp = objectworld(10, horizon=20, features="discrete", seed=seed)
        for n in evd:
            demos = expert_demos(mdp, n, seed=100 + seed)
            reward = MaxEntIRL(mdp, variant="maxent", lr=0.1).fit(demos, 100).reward
            evd[n].append(expected_value_difference(mdp, mdp.reward, reward))
    few, many = sum(evd[2]) / 3, sum(evd[128]) / 3
    assert many < 0.6 * few, evd


def test_deep_maxent_beats_linear_on_binaryworld():
    """The binaryworld reward is non-linear in the features: Deep MaxEnt's EVD is far below linear MaxEnt's."""
    for seed in range(2):
        mdp = binaryworld(8, horizon=20, seed=seed)
        demos = expert_demos(mdp, 64, seed=seed)
        linear = MaxEntIRL(mdp, variant="causal", lr=0.1).fit(demos, 100).reward
        torch.manual_seed(seed)
        net = DeepReward.for_mdp(mdp, (32, 32))
        deep = MaxEntIRL(mdp, net, variant="causal", lr=0.01, weight_decay=1e-4, reward_l2=1e-2).fit(demos, 150).reward
        evd_linear = expected_value_difference(mdp, mdp.reward, linear)
        evd_deep = expected_value_difference(mdp, mdp.reward, deep)
        assert evd_deep < 0.5 * evd_linear, (seed, evd_deep, evd_linear)
        assert reward_correlation(mdp.reward, deep) > reward_correlation(mdp.reward, linear)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_maxent_learns_objectworld_from_sampled_demos(seed):
    """Learning check: from 32 sampled expert demos on a 16x16 objectworld (T=30), the greedy policy of the
    learned reward is far closer to optimal than a uniform random policy, under the true reward.

    Stated margin: linear MaxEnt (Ziebart 2008, 100 iterations) EVD <= 0.25 x the uniform policy's, Deep MaxEnt
    (causal, 150 iterations) <= 0.1 x. Measured, seeds 0 / 1 / 2 / 3 (uniform, linear, deep):
    26.95, 1.54, 0.57 / 27.06, 1.93, 0.48 / 29.31, 3.41, 1.35 / 33.56, 5.35, 1.05 (~3 s per seed).
    """
    mdp = objectworld(16, horizon=30, seed=seed)
    demos = expert_demos(mdp, 32, seed=seed)
    evd_uniform = expected_value_difference(mdp, mdp.reward, policy=uniform_policy(mdp))
    linear = MaxEntIRL(mdp, variant="maxent", lr=0.05).fit(demos, 100).reward
    torch.manual_seed(seed)
    net = DeepReward.for_mdp(mdp, (32, 32))
    deep = MaxEntIRL(mdp, net, variant="causal", lr=0.01, weight_decay=1e-4, reward_l2=1e-2).fit(demos, 150).reward
    evd_linear = expected_value_difference(mdp, mdp.reward, linear)
    evd_deep = expected_value_difference(mdp, mdp.reward, deep)
    assert evd_linear <= 0.25 * evd_uniform, (evd_linear, evd_uniform)
    assert evd_deep <= 0.1 * evd_uniform, (evd_deep, evd_uniform)


def test_irl_never_reads_the_true_reward():
    """Poison the MDP's true reward with NaN after making the demos: every learner's output stays finite."""
    mdp = objectworld(6, horizon=8, features="discrete", max_distance=3, seed=0)
    demos = expert_demos(mdp, 8)
    clean = MaxEntIRL(mdp, variant="maxent").fit(demos, 5).reward
    mdp.reward = torch.full_like(mdp.reward, float("nan"))
    for learner in (
        MaxEntIRL(mdp, variant="maxent"),
        MaxEntIRL(mdp, variant="causal"),
        MaxEntIRL(mdp, DeepReward.for_mdp(mdp, (8,)), variant="causal"),
    ):
        assert torch.isfinite(learner.fit(demos, 5).reward).all()
    torch.testing.assert_close(MaxEntIRL(mdp, variant="maxent").fit(demos, 5).reward, clean, rtol=0, atol=0)
    res = ProjectionApprenticeship(mdp, demos.feature_expectations(mdp)).fit(3)
    assert torch.isfinite(res.reward).all() and torch.isfinite(res.mixture_weights).all()


def test_determinism_and_resume_equal_uninterrupted():
    mdp = binaryworld(5, horizon=6, seed=0)
    demos = expert_demos(mdp, 8)

    def make():
        torch.manual_seed(0)
        return MaxEntIRL(mdp, DeepReward.for_mdp(mdp, (8,)), variant="causal", lr=0.01, reward_l2=1e-2)

    full = make()
    full.fit(demos, 6)
    again = make()
    again.fit(demos, 6)
    torch.testing.assert_close(full.reward(), again.reward(), rtol=0, atol=0)
    first = make()
    first.fit(demos, 3)
    state = {k: v for k, v in first.state_dict().items()}
    torch.manual_seed(123)  # a different global RNG must not matter after a restore
    resumed = MaxEntIRL(mdp, DeepReward.for_mdp(mdp, (8,)), variant="causal", lr=0.01, reward_l2=1e-2)
    resumed.load_state_dict(state)
    resumed.fit(demos, 3)
    assert resumed.iteration == 6
    torch.testing.assert_close(resumed.reward(), full.reward(), rtol=0, atol=0)


class TestMetrics:
    def test_evd_zero_for_true_reward_and_nonnegative(self):
        mdp = objectworld(6, horizon=10, seed=0)
        assert expected_value_difference(mdp, mdp.reward, mdp.reward) == pytest.approx(0.0, abs=1e-12)
        assert expected_value_difference(mdp, mdp.reward, 3.0 * mdp.reward + 1.0) == pytest.approx(0.0, abs=1e-12)
        g = torch.Generator().manual_seed(0)
        for _ in range(3):
            assert (
                expected_value_difference(mdp, mdp.reward, torch.randn(36, generator=g, dtype=torch.float64)) >= -1e-12
            )
        assert expected_value_difference(mdp, mdp.reward, policy=uniform_policy(mdp)) > 0

    def test_reward_correlation(self):
        r = torch.randn(20, dtype=torch.float64)
        assert reward_correlation(r, 2 * r + 3) == pytest.approx(1.0)
        assert reward_correlation(r, -r) == pytest.approx(-1.0)
        with pytest.raises(ValueError, match=r"learned_reward: expected the shape of true_reward \(20,\), got \(19,\)"):
            reward_correlation(r, r[:19])

    def test_evd_arguments(self):
        mdp = gridworld(3)
        with pytest.raises(ValueError, match="give exactly one of learned_reward"):
            expected_value_difference(mdp, mdp.reward)
        with pytest.raises(ValueError, match=r"mixture_weights: expected shape \(2,\)"):
            expected_value_difference(mdp, mdp.reward, policy=[uniform_policy(mdp)] * 2, mixture_weights=torch.ones(3))
