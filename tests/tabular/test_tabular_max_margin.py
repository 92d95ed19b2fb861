"""Apprenticeship learning, max-margin form (Abbeel & Ng 2004): the exact QP solver and the loop."""

from __future__ import annotations

import itertools
import math

import pytest
import torch

from torchrl_irl.tabular import (
    FiniteMDP,
    MaxMarginApprenticeship,
    ProjectionApprenticeship,
    expected_value_difference,
    max_margin_apprenticeship,
    min_norm_point,
    objectworld,
    sample_trajectories,
    uniform_policy,
    value_iteration,
)

pytestmark = pytest.mark.usefixtures("one_thread")


def _brute_force(points: torch.Tensor) -> float:
    """Exact distance from the origin to conv(points): the minimiser is the affine minimiser of some face."""
    best = math.inf
    n = points.shape[0]
    for k in range(1, n + 1):
        for subset in itertools.combinations(range(n), k):
            p = points[list(subset)]
            kkt = torch.zeros(k + 1, k + 1, dtype=torch.float64)
            kkt[:k, :k], kkt[:k, k], kkt[k, :k] = p @ p.T, 1.0, 1.0
            rhs = torch.zeros(k + 1, dtype=torch.float64)
            rhs[k] = 1.0
            alpha = torch.linalg.lstsq(kkt, rhs.unsqueeze(-1)).solution.squeeze(-1)[:k]
            if bool((alpha >= -1e-12).all()):
                best = min(best, float((alpha @ p).norm()))
    return best


def test_min_norm_point_by_hand():
    res = min_norm_point(torch.tensor([[1.0, 0.0], [0.0, 1.0]]))
    torch.testing.assert_close(res.point, torch.tensor([0.5, 0.5], dtype=torch.float64))
    torch.testing.assert_close(res.weights, torch.tensor([0.5, 0.5], dtype=torch.float64))
    # a vertex is nearest: (1,1) of the triangle (1,1), (2,0), (3,3)
    res = min_norm_point(torch.tensor([[2.0, 0.0], [1.0, 1.0], [3.0, 3.0]]))
    torch.testing.assert_close(res.weights, torch.tensor([0.0, 1.0, 0.0], dtype=torch.float64))
    # the origin inside the hull: distance 0
    assert min_norm_point(torch.tensor([[1.0, 1.0], [-1.0, -1.0], [3.0, 3.0]])).distance < 1e-12


@pytest.mark.parametrize("seed", range(8))
def test_min_norm_point_equals_brute_force(seed):
    g = torch.Generator().manual_seed(seed)
    points = torch.randn(6, 3, generator=g, dtype=torch.float64) + 0.5 * seed / 8
    res = min_norm_point(points)
    assert res.distance == pytest.approx(_brute_force(points), abs=1e-9)
    assert bool((res.weights >= 0).all()) and float(res.weights.sum()) == pytest.approx(1.0)
    torch.testing.assert_close(res.weights @ points, res.point)


def test_min_norm_point_refuses_bad_input():
    with pytest.raises(ValueError, match="non-empty"):
        min_norm_point(torch.zeros(0, 3))
    with pytest.raises(ValueError, match="finite"):
        min_norm_point(torch.tensor([[float("nan"), 0.0]]))


def _bandit() -> FiniteMDP:
    """One state, three actions with one-hot features, one decision: mu(pi) is pi's action distribution."""
    transitions = torch.ones(1, 3, 1, dtype=torch.float64)
    features = torch.eye(3, dtype=torch.float64).unsqueeze(0)  # (S=1, A=3, d=3)
    return FiniteMDP(transitions, features=features, horizon=1)


def test_max_margin_on_a_hand_checkable_bandit():
    """mu_E = e1 (the expert takes action 0); pi^(0) uniform: t^(1) = ||(2/3, -1/3, -1/3)|| = sqrt(6)/3, w along it
    picks action 0, so mu^(1) = e1 and t^(2) = 0: the mixture is all pi^(1)."""
    mdp = _bandit()
    mu_e = torch.tensor([1.0, 0.0, 0.0], dtype=torch.float64)
    learner = MaxMarginApprenticeship(mdp, mu_e, epsilon=1e-9)
    first = learner.step()
    assert first["margin"] == pytest.approx(math.sqrt(6) / 3)
    torch.testing.assert_close(learner.weights[0], torch.tensor([2.0, -1.0, -1.0], dtype=torch.float64) / math.sqrt(6))
    assert first["gap"] == pytest.approx(0.0, abs=1e-12)
    res = learner.fit(5)
    assert res.converged and res.margins[-1] == pytest.approx(0.0, abs=1e-12) and len(res.policies) == 2
    torch.testing.assert_close(res.mixture_weights, torch.tensor([0.0, 1.0], dtype=torch.float64))
    torch.testing.assert_close(res.mixture_feature_expectations, mu_e)


@pytest.fixture()
def world():
    mdp = objectworld(8, horizon=16, features="discrete", max_distance=4, seed=0)
    expert = value_iteration(mdp, mdp.reward).policy
    demos = sample_trajectories(mdp, expert, 64, generator=torch.Generator().manual_seed(0))
    return mdp, demos


def test_margins_are_exact_hull_distances_and_never_increase(world):
    mdp, demos = world
    mu_e = demos.feature_expectations(mdp)
    learner = MaxMarginApprenticeship(mdp, mu_e, epsilon=0.0)
    for i in range(12):
        learner.step()
        if i < 8:  # brute force over every face of the hull (2^n subsets): exact, for the first 8 iterations
            hull = torch.stack(learner.feature_expectations[:-1])  # the policies the margin was measured against
            assert learner.margins[-1] == pytest.approx(_brute_force(mu_e - hull), abs=1e-9)
    margins = torch.tensor(learner.margins)
    assert (margins[1:] <= margins[:-1] + 1e-12).all(), learner.margins
    res = learner.result()
    gap = float((mu_e - res.mixture_feature_expectations).norm())
    assert gap <= res.margins[-1] + 1e-9  # the final mixture includes the last policy too
    # it imitates, at least as closely as the projection method with the same number of iterations
    projection = ProjectionApprenticeship(mdp, mu_e, epsilon=0.0).fit(12)
    assert res.margins[-1] <= projection.margins[-1] + 1e-9
    evd = expected_value_difference(mdp, mdp.reward, policy=res.policies, mixture_weights=res.mixture_weights)
    assert evd < 0.5 * expected_value_difference(mdp, mdp.reward, policy=uniform_policy(mdp))


def test_state_dict_round_trip_and_function(world):
    mdp, demos = world
    mu_e = demos.feature_expectations(mdp)
    a = MaxMarginApprenticeship(mdp, mu_e, epsilon=0.0)
    a.fit(3)
    b = MaxMarginApprenticeship(mdp, mu_e, epsilon=0.0)
    b.load_state_dict(a.state_dict())
    a.step(), b.step()
    assert a.margins == pytest.approx(b.margins, rel=1e-12)  # lstsq may round differently on re-laid memory
    res = max_margin_apprenticeship(mdp, demos, num_iterations=4, epsilon=0.0)
    assert len(res.margins) == 4
    with pytest.raises(ValueError, match="expected shape"):
        MaxMarginApprenticeship(mdp, mu_e[:-1])
