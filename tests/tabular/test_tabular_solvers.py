"""Exact solvers against brute-force enumeration of trajectories, linear algebra, and Monte-Carlo rollouts."""

from __future__ import annotations

import itertools
import math

import pytest
import torch

from torchrl_irl.tabular import (
    FiniteMDP,
    gridworld,
    objectworld,
    policy_evaluation,
    sample_trajectories,
    soft_value_iteration,
    soft_visitation,
    state_action_visitation,
    state_visitation,
    uniform_policy,
    value_iteration,
)

pytestmark = pytest.mark.usefixtures("one_thread")


S, A, T = 3, 2, 3


def tiny_mdp(*, deterministic: bool, discount: float = 1.0, seed: int = 0) -> tuple[FiniteMDP, torch.Tensor]:
    g = torch.Generator().manual_seed(seed)
    if deterministic:
        nxt = torch.randint(S, (S, A), generator=g)
        p = torch.zeros(S, A, S, dtype=torch.float64).scatter_(2, nxt.unsqueeze(-1), 1.0)
    else:
        p = torch.rand(S, A, S, generator=g, dtype=torch.float64) + 0.1
        p = p / p.sum(-1, keepdim=True)
    p0 = torch.rand(S, generator=g, dtype=torch.float64) + 0.2
    reward = torch.randn(S, A, generator=g, dtype=torch.float64)
    mdp = FiniteMDP(p, features=torch.eye(S), horizon=T, discount=discount, initial_distribution=p0 / p0.sum())
    return mdp, reward


def trajectories(mdp: FiniteMDP, s0: int):
    """Every (states, actions, dynamics probability) of horizon T from s0 (the last action has no successor)."""
    p = mdp.dense_transitions()
    for actions in itertools.product(range(A), repeat=T):
        for rest in itertools.product(range(S), repeat=T - 1):
            states = (s0, *rest)
            prob = math.prod(float(p[states[t], actions[t], states[t + 1]]) for t in range(T - 1))
            if prob > 0:
                yield states, actions, prob


def ret(reward: torch.Tensor, states, actions, discount: float = 1.0) -> float:
    return sum(discount**t * float(reward[s, a]) for t, (s, a) in enumerate(zip(states, actions, strict=True)))


class TestSoftValueIterationBruteForce:
    @pytest.mark.parametrize("deterministic", [True, False])
    def test_maxent_partition_function(self, deterministic):
        """Ziebart et al. 2008: V_0(s) = log sum_tau prod p(s'|s,a) exp R(tau), enumerated."""
        mdp, reward = tiny_mdp(deterministic=deterministic)
        res = soft_value_iteration(mdp, reward, variant="maxent")
        for s0 in range(S):
            z = sum(prob * math.exp(ret(reward, st, ac)) for st, ac, prob in trajectories(mdp, s0))
            assert res.initial_values[s0].item() == pytest.approx(math.log(z), rel=1e-12, abs=1e-12)

    @pytest.mark.parametrize("deterministic", [True, False])
    @pytest.mark.parametrize("discount", [1.0, 0.8])
    def test_causal_value_is_max_entropy_regularised_return(self, deterministic, discount):
        """Ziebart 2010: V_0(s) = max_pi E[sum_t gamma^t (r - log pi_t)], enumerated for pi and perturbations."""
        mdp, reward = tiny_mdp(deterministic=deterministic, discount=discount)
        res = soft_value_iteration(mdp, reward, variant="causal")

        def objective(log_pi: torch.Tensor, s0: int) -> float:
            total = 0.0
            for st, ac, prob in trajectories(mdp, s0):
                lp = [float(log_pi[t, st[t], ac[t]]) for t in range(T)]
                w = prob * math.exp(sum(lp))
                total += w * sum(discount**t * (float(reward[st[t], ac[t]]) - lp[t]) for t in range(T))
            return total

        g = torch.Generator().manual_seed(1)
        for s0 in range(S):
            best = res.initial_values[s0].item()
            assert objective(res.log_policy, s0) == pytest.approx(best, rel=1e-12, abs=1e-12)
            for _ in range(3):  # any other policy scores lower
                other = torch.log_softmax(
                    res.log_policy + 0.5 * torch.randn(T, S, A, generator=g, dtype=torch.float64), -1
                )
                assert objective(other, s0) < best - 1e-9

    def test_deterministic_variants_agree_and_give_exp_return_distribution(self):
        mdp, reward = tiny_mdp(deterministic=True)
        causal = soft_value_iteration(mdp, reward, variant="causal")
        maxent = soft_value_iteration(mdp, reward, variant="maxent")
        torch.testing.assert_close(causal.values, maxent.values)
        for s0 in range(S):
            for st, ac, _ in trajectories(mdp, s0):
                p_pi = math.exp(sum(float(causal.log_policy[t, st[t], ac[t]]) for t in range(T)))
                assert p_pi == pytest.approx(math.exp(ret(reward, st, ac) - causal.initial_values[s0].item()))

    @pytest.mark.parametrize("conditioned", [False, True])
    def test_maxent_visitation_is_expectation_under_trajectory_distribution(self, conditioned):
        """The tilted forward pass equals visitation counts under p(tau) ~ p0 prod p exp R, enumerated."""
        mdp, reward = tiny_mdp(deterministic=False, seed=3)
        res = soft_value_iteration(mdp, reward, variant="maxent")
        start = torch.tensor([0.5, 0.0, 0.5], dtype=torch.float64) if conditioned else None
        counts = torch.zeros(S, A, dtype=torch.float64)
        total = 0.0
        for s0 in range(S):
            weights = [(st, ac, prob * math.exp(ret(reward, st, ac))) for st, ac, prob in trajectories(mdp, s0)]
            z = sum(w for *_, w in weights)
            scale = float(start[s0]) / z if conditioned else float(mdp.initial_distribution[s0])
            for st, ac, w in weights:
                for s, a in zip(st, ac, strict=True):
                    counts[s, a] += scale * w
            total += scale * z
        if not conditioned:
            counts /= total
        torch.testing.assert_close(soft_visitation(mdp, res, start_distribution=start), counts)


class TestHardSolvers:
    def test_value_iteration_is_best_deterministic_policy(self):
        mdp, reward = tiny_mdp(deterministic=False, seed=2)
        res = value_iteration(mdp, reward)
        eye = torch.eye(A, dtype=torch.float64)
        best = torch.full((S,), -math.inf, dtype=torch.float64)
        for choice in itertools.product(range(A), repeat=T * S):  # all 2^9 time-varying deterministic policies
            pi = eye[torch.tensor(choice).view(T, S)]
            best = torch.maximum(best, policy_evaluation(mdp, pi, reward)[0])
        torch.testing.assert_close(res.initial_values, best)
        torch.testing.assert_close(policy_evaluation(mdp, res.policy, reward)[0], best)

    def test_policy_evaluation_by_enumeration(self):
        mdp, reward = tiny_mdp(deterministic=False, discount=0.9, seed=4)
        pi = torch.softmax(torch.randn(T, S, A, generator=torch.Generator().manual_seed(0), dtype=torch.float64), -1)
        values = policy_evaluation(mdp, pi, reward)
        for s0 in range(S):
            expected = sum(
                prob * math.prod(float(pi[t, st[t], ac[t]]) for t in range(T)) * ret(reward, st, ac, 0.9)
                for st, ac, prob in trajectories(mdp, s0)
            )
            assert values[0, s0].item() == pytest.approx(expected, rel=1e-12)


class TestInfiniteHorizon:
    def test_discounted_soft_fixed_point_and_limit(self):
        mdp = gridworld(4, wind=0.2, horizon=None, discount=0.9)
        res = soft_value_iteration(mdp, mdp.reward)
        assert res.converged
        p = mdp.dense_transitions()
        q = mdp.reward.unsqueeze(-1) + 0.9 * torch.einsum("sat,t->sa", p, res.values)
        torch.testing.assert_close(res.values, torch.logsumexp(q, -1), atol=1e-9, rtol=0)
        long = soft_value_iteration(gridworld(4, wind=0.2, horizon=400, discount=0.9), mdp.reward)
        torch.testing.assert_close(long.initial_values, res.values, atol=1e-9, rtol=0)

    def test_discounted_evaluation_and_visitation_by_linear_algebra(self):
        mdp = objectworld(5, horizon=None, discount=0.8, seed=0)
        pi = soft_value_iteration(mdp, mdp.reward).policy
        p_pi = torch.einsum("sa,sat->st", pi, mdp.dense_transitions())
        eye = torch.eye(25, dtype=torch.float64)
        v = torch.linalg.solve(eye - 0.8 * p_pi, (pi * mdp.reward.unsqueeze(-1)).sum(-1))
        torch.testing.assert_close(policy_evaluation(mdp, pi, mdp.reward), v, atol=1e-8, rtol=0)
        mu = torch.linalg.solve(eye - 0.8 * p_pi.T, mdp.initial_distribution)
        torch.testing.assert_close(state_action_visitation(mdp, pi), mu.unsqueeze(-1) * pi, atol=1e-8, rtol=0)
        hard = value_iteration(mdp, mdp.reward)
        assert hard.converged
        torch.testing.assert_close(policy_evaluation(mdp, hard.policy, mdp.reward), hard.values, atol=1e-8, rtol=0)


def test_visitation_matches_monte_carlo():
    """mu_{t+1}(s') = sum mu_t(s) pi_t(a|s) p(s'|s,a) against 20000 seeded rollouts, per step."""
    mdp = gridworld(4, wind=0.3, horizon=6)
    reward = torch.randn(16, generator=torch.Generator().manual_seed(0), dtype=torch.float64)
    pi = soft_value_iteration(mdp, reward).policy
    exact = state_action_visitation(mdp, pi, per_step=True)  # (T, S, A)
    n = 20_000
    demos = sample_trajectories(mdp, pi, n, generator=torch.Generator().manual_seed(1))
    flat = (torch.arange(6) * 80 + demos.states * 5 + demos.actions).reshape(-1)
    empirical = torch.bincount(flat, minlength=6 * 80).view(6, 16, 5).double() / n
    sigma = (exact * (1 - exact) / n).sqrt()
    assert ((empirical - exact).abs() <= 5 * sigma + 1e-3).all()
    torch.testing.assert_close(exact.sum((1, 2)), torch.ones(6, dtype=torch.float64))
    torch.testing.assert_close(demos.state_action_visitation(mdp), empirical.sum(0))


def test_visitation_against_dense_recursion_and_normalisation():
    mdp = objectworld(6, horizon=7, discount=0.95, seed=1)
    pi = soft_value_iteration(mdp, mdp.reward).policy
    p = mdp.dense_transitions()
    mu = mdp.initial_distribution
    expected = torch.zeros(36, 5, dtype=torch.float64)
    for t in range(7):
        expected += 0.95**t * mu.unsqueeze(-1) * pi[t]
        mu = torch.einsum("s,sa,sat->t", mu, pi[t], p)
    torch.testing.assert_close(state_action_visitation(mdp, pi), expected)
    assert float(state_visitation(mdp, uniform_policy(mdp)).sum()) == pytest.approx(sum(0.95**t for t in range(7)))
