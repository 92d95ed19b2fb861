"""Tabular inverse RL: finite MDPs, exact (soft) dynamic programming, MaxEnt / causal / Deep MaxEnt IRL,
apprenticeship learning, and their metrics.

* :class:`FiniteMDP` -- transitions in a sparse successor-slot layout (dense and torch-sparse inputs are
  converted), state or state-action features, ``p0``, finite horizon or discount.
* :func:`gridworld`, :func:`objectworld` (Levine et al. 2011), :func:`binaryworld` (Wulfmeier et al. 2016).
* :func:`value_iteration`, :func:`soft_value_iteration` (finite horizon and discounted),
  :func:`policy_evaluation`, :func:`state_action_visitation`, :func:`sample_trajectories`.
* :class:`MaxEntIRL` with :class:`LinearReward` (Ziebart et al. 2008; causal: Ziebart 2010) or
  :class:`DeepReward` (Wulfmeier et al. 2016, arXiv:1507.04888).
* :class:`ProjectionApprenticeship` and :class:`MaxMarginApprenticeship` (Abbeel & Ng 2004: projection and
  max-margin forms; the QP solved exactly by :func:`min_norm_point`).
* :func:`expected_value_difference`, :func:`feature_expectation_distance`, :func:`reward_correlation`.
* :class:`FiniteMDPEnv`: a TorchRL env view of a finite MDP.
"""

from torchrl_irl.tabular.apprenticeship import ApprenticeshipResult, ProjectionApprenticeship, apprenticeship_learning
from torchrl_irl.tabular.demos import Demonstrations
from torchrl_irl.tabular.env import FiniteMDPEnv
from torchrl_irl.tabular.max_margin import (
    MaxMarginApprenticeship,
    MinNormPoint,
    max_margin_apprenticeship,
    min_norm_point,
)
from torchrl_irl.tabular.maxent import (
    DeepReward,
    LinearReward,
    MaxEntGradient,
    MaxEntIRL,
    MaxEntResult,
    deep_maxent_irl,
    demo_visitation,
    maxent_gradient,
    maxent_irl,
)
from torchrl_irl.tabular.mdp import FiniteMDP
from torchrl_irl.tabular.metrics import (
    expected_value_difference,
    feature_expectation_distance,
    optimal_value,
    reward_correlation,
)
from torchrl_irl.tabular.solvers import (
    SoftValueResult,
    ValueResult,
    check_policy,
    expected_return,
    policy_evaluation,
    sample_trajectories,
    soft_value_iteration,
    soft_visitation,
    state_action_visitation,
    state_visitation,
    uniform_policy,
    value_iteration,
)
from torchrl_irl.tabular.worlds import ACTION_NAMES, binaryworld, grid_successors, gridworld, objectworld, wind_matrix

__all__ = [
    "ACTION_NAMES",
    "ApprenticeshipResult",
    "DeepReward",
    "Demonstrations",
    "FiniteMDP",
    "FiniteMDPEnv",
    "LinearReward",
    "MaxEntGradient",
    "MaxEntIRL",
    "MaxEntResult",
    "MaxMarginApprenticeship",
    "MinNormPoint",
    "ProjectionApprenticeship",
    "SoftValueResult",
    "ValueResult",
    "apprenticeship_learning",
    "max_margin_apprenticeship",
    "min_norm_point",
    "binaryworld",
    "check_policy",
    "deep_maxent_irl",
    "demo_visitation",
    "expected_return",
    "expected_value_difference",
    "feature_expectation_distance",
    "grid_successors",
    "gridworld",
    "maxent_gradient",
    "maxent_irl",
    "objectworld",
    "optimal_value",
    "policy_evaluation",
    "reward_correlation",
    "sample_trajectories",
    "soft_value_iteration",
    "soft_visitation",
    "state_action_visitation",
    "state_visitation",
    "uniform_policy",
    "value_iteration",
    "wind_matrix",
]
