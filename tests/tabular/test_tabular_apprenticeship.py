"""Apprenticeship learning, projection method (Abbeel & Ng 2004)."""

from __future__ import annotations

import pytest
import torch

from torchrl_irl.tabular import (
    ProjectionApprenticeship,
    apprenticeship_learning,
    expected_value_difference,
    feature_expectation_distance,
    objectworld,
    sample_trajectories,
    state_action_visitation,
    uniform_policy,
    value_iteration,
)

pytestmark = pytest.mark.usefixtures("one_thread")


@pytest.fixture()
def world():
    mdp = objectworld(8, horizon=16, features="discrete", max_distance=4, seed=0)
    expert = value_iteration(mdp, mdp.reward).policy
    demos = sample_trajectories(mdp, expert, 64, generator=torch.Generator().manual_seed(0))
    return mdp, demos


def test_margin_decreases_and_mixture_is_consistent(world):
    mdp, demos = world
    mu_e = demos.feature_expectations(mdp)
    res = apprenticeship_learning(mdp, demos, num_iterations=15, epsilon=0.0)
    margins = torch.tensor(res.margins)
    assert (margins[1:] <= margins[:-1] + 1e-12).all(), res.margins
    assert res.margins[-1] < 0.3 * res.margins[0]
    w = res.mixture_weights
    assert (w >= 0).all() and float(w.sum()) == pytest.approx(1.0)
    assert len(res.policies) == w.numel() == res.feature_expectations.shape[0]
    # the mixture's feature expectations are mu_bar, and mu_bar is where the margin was measured from
    torch.testing.assert_close(w @ res.feature_expectations, res.mixture_feature_expectations)
    assert res.weights.shape == (len(res.policies) - 1, mdp.feature_dim)
    for pi, mu in zip(res.policies, res.feature_expectations, strict=True):
        torch.testing.assert_close(mdp.feature_expectations(state_action_visitation(mdp, pi)), mu)
    assert float((mu_e - res.mixture_feature_expectations).norm()) <= res.margins[-1] + 1e-12
    # the mixture imitates: far better than the uniform policy it started from
    evd_mixture = expected_value_difference(mdp, mdp.reward, policy=res.policies, mixture_weights=w)
    evd_uniform = expected_value_difference(mdp, mdp.reward, policy=uniform_policy(mdp))
    assert evd_mixture < 0.5 * evd_uniform
    assert feature_expectation_distance(mdp, res.policies[0], mu_e) == pytest.approx(res.margins[0])


def test_stops_at_epsilon_and_state_dict_round_trip(world):
    mdp, demos = world
    mu_e = demos.feature_expectations(mdp)
    big = ProjectionApprenticeship(mdp, mu_e, epsilon=1e6)
    res = big.fit(10)
    assert res.converged and len(res.margins) == 1 and len(res.policies) == 1
    a = ProjectionApprenticeship(mdp, mu_e, epsilon=0.0)
    a.fit(3)
    b = ProjectionApprenticeship(mdp, mu_e, epsilon=0.0)
    b.load_state_dict(a.state_dict())
    a.fit(2)
    b.fit(2)
    assert a.margins == b.margins
    torch.testing.assert_close(a.mixture_weights, b.mixture_weights)
