"""Apprenticeship learning via inverse RL, projection method (Abbeel & Ng 2004, ICML, Sec. 3.1).

With feature expectations ``mu(pi) = E[sum_t gamma^t phi(s_t, a_t) | pi]`` and the expert's ``mu_E``::

    pi^(0): any policy (uniform),  mu_bar^(0) = mu(pi^(0))
    repeat i = 1, 2, ...:
        w^(i) = mu_E - mu_bar^(i-1),   t^(i) = ||w^(i)||_2           (the margin)
        stop if t^(i) <= epsilon
        pi^(i) = optimal policy for r = w^(i) . phi                (value iteration)
        mu^(i) = mu(pi^(i))
        alpha  = (mu^(i) - mu_bar)^T (mu_E - mu_bar) / ||mu^(i) - mu_bar||^2
        mu_bar^(i) = mu_bar^(i-1) + alpha (mu^(i) - mu_bar^(i-1))  (orthogonal projection of mu_E on the line)

``mu_bar`` is kept a convex combination of the ``mu^(j)`` by clipping ``alpha`` to ``[0, 1]`` (it already lies
there when ``pi^(i)`` is exactly optimal), so the *mixture* that picks ``pi^(j)`` with probability
``lambda_j`` at the start of an episode has feature expectations ``mu_bar``, and the margin never increases.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass
from typing import Any

import torch
from torch import Tensor
from tqdm.auto import tqdm

from torchrl_irl.tabular.demos import Demonstrations
from torchrl_irl.tabular.mdp import FiniteMDP
from torchrl_irl.tabular.solvers import state_action_visitation, uniform_policy, value_iteration

logger = logging.getLogger(__name__)

__all__ = [
    "ApprenticeshipResult",
    "ProjectionApprenticeship",
    "apprenticeship_learning",
    "check_expert_feature_expectations",
    "initial_policy",
]


@dataclass
class ApprenticeshipResult:
    """Output of the projection method.

    Attributes:
        policies: ``[pi^(0), pi^(1), ...]`` (one-hot, ``(T, S, A)`` or ``(S, A)``).
        mixture_weights: ``lambda`` over ``policies`` (non-negative, sums to 1), ``(n,)``.
        margins: ``t^(i) = ||mu_E - mu_bar^(i-1)||_2`` at each iteration (non-increasing).
        weights: reward weights ``w^(i)`` per iteration, ``(n - 1, d)``.
        feature_expectations: ``mu(pi^(j))``, ``(n, d)``.
        mixture_feature_expectations: ``mu_bar``, ``(d,)`` (equals ``lambda @ feature_expectations``).
        reward: the last reward ``w . phi``, ``(S,)`` or ``(S, A)``.
        converged: whether ``margin <= epsilon`` was reached.
    """

    policies: list[Tensor]
    mixture_weights: Tensor
    margins: list[float]
    weights: Tensor
    feature_expectations: Tensor
    mixture_feature_expectations: Tensor
    reward: Tensor
    converged: bool


def check_expert_feature_expectations(mdp: FiniteMDP, mu_expert: Tensor, epsilon: float) -> Tensor:
    """``mu_E`` checked (shape ``(feature_dim,)``, ``epsilon >= 0``) and put on the MDP's device and dtype."""
    if not isinstance(mu_expert, Tensor) or tuple(mu_expert.shape) != (mdp.feature_dim,):
        shape = tuple(getattr(mu_expert, "shape", ()))
        raise ValueError(
            f"expert_feature_expectations: expected shape (feature_dim,) = ({mdp.feature_dim},), got {shape}. "
            "Fix: demos.feature_expectations(mdp)."
        )
    if epsilon < 0:
        raise ValueError(f"epsilon: expected >= 0, got {epsilon}.")
    return mu_expert.to(device=mdp.device, dtype=mdp.dtype)


def initial_policy(mdp: FiniteMDP) -> Tensor:
    """``pi^(0)``: the uniform policy (time-indexed ``(T, S, A)`` on a finite horizon)."""
    pi0 = uniform_policy(mdp)
    return pi0 if mdp.horizon is None else pi0.expand(mdp.horizon, -1, -1).contiguous()


class ProjectionApprenticeship:
    """Abbeel & Ng (2004) projection method, one :meth:`step` per iteration (checkpointable).

    Args:
        mdp: the MDP (its ``reward`` is never read).
        expert_feature_expectations: ``mu_E`` ``(d,)``, e.g. ``demos.feature_expectations(mdp)``.

    Keyword Args:
        epsilon: stop when the margin ``t <= epsilon``.

    Example:
        >>> import torch
        >>> from torchrl_irl.tabular import ProjectionApprenticeship, gridworld, sample_trajectories
        >>> from torchrl_irl.tabular import value_iteration
        >>> mdp = gridworld(4, horizon=8)
        >>> demos = sample_trajectories(mdp, value_iteration(mdp, mdp.reward).policy, 32,
        ...                             generator=torch.Generator().manual_seed(0))
        >>> res = ProjectionApprenticeship(mdp, demos.feature_expectations(mdp)).fit(10)
        >>> bool(res.margins[-1] <= res.margins[0])
        True
    """

    def __init__(self, mdp: FiniteMDP, expert_feature_expectations: Tensor, *, epsilon: float = 1e-3) -> None:
        self.mdp = mdp
        self.mu_expert = check_expert_feature_expectations(mdp, expert_feature_expectations, epsilon)
        self.epsilon = float(epsilon)
        pi0 = initial_policy(mdp)
        self.policies: list[Tensor] = [pi0]
        self.feature_expectations: list[Tensor] = [self._mu(pi0)]
        self.mu_bar = self.feature_expectations[0].clone()
        self.mixture_weights = torch.ones(1, dtype=mdp.dtype, device=mdp.device)
        self.margins: list[float] = []
        self.weights: list[Tensor] = []
        self.converged = False

    def _mu(self, policy: Tensor) -> Tensor:
        return self.mdp.feature_expectations(state_action_visitation(self.mdp, policy))

    def _reward(self, w: Tensor) -> Tensor:
        return self.mdp.features @ w

    @property
    def iteration(self) -> int:
        return len(self.margins)

    def step(self) -> dict[str, float]:
        """One projection iteration; returns ``margin`` (``t^(i)``) and ``distance`` (``||mu_E - mu_bar^(i)||``)."""
        w = self.mu_expert - self.mu_bar
        margin = float(w.norm())
        self.margins.append(margin)
        if margin <= self.epsilon:
            self.converged = True
            return {"margin": margin, "distance": margin, "alpha": 0.0}
        policy = value_iteration(self.mdp, self._reward(w)).policy
        mu = self._mu(policy)
        direction = mu - self.mu_bar
        denom = float(direction @ direction)
        alpha = 0.0 if denom == 0.0 else float(direction @ w) / denom
        alpha = min(max(alpha, 0.0), 1.0)
        self.mu_bar = self.mu_bar + alpha * direction
        self.mixture_weights = torch.cat(
            [(1.0 - alpha) * self.mixture_weights, torch.tensor([alpha], dtype=w.dtype, device=w.device)]
        )
        self.policies.append(policy)
        self.feature_expectations.append(mu)
        self.weights.append(w)
        if denom == 0.0:
            logger.info("apprenticeship: the new policy repeats mu_bar; the projection cannot progress (stopping).")
            self.converged = True
        return {"margin": margin, "distance": float((self.mu_expert - self.mu_bar).norm()), "alpha": alpha}

    def fit(self, num_iterations: int, *, progress: bool = False) -> ApprenticeshipResult:
        """Up to ``num_iterations`` steps (fewer if the margin reaches ``epsilon``)."""
        for _ in tqdm(range(num_iterations), desc="apprenticeship (projection)", disable=not progress):
            if self.converged:
                break
            self.step()
        return self.result()

    def result(self) -> ApprenticeshipResult:
        d = self.mdp.feature_dim
        weights = (
            torch.stack(self.weights)
            if self.weights
            else torch.zeros(0, d, dtype=self.mdp.dtype, device=self.mdp.device)
        )
        last_w = self.weights[-1] if self.weights else self.mu_expert - self.mu_bar
        return ApprenticeshipResult(
            policies=list(self.policies),
            mixture_weights=self.mixture_weights.clone(),
            margins=list(self.margins),
            weights=weights,
            feature_expectations=torch.stack(self.feature_expectations),
            mixture_feature_expectations=self.mu_bar.clone(),
            reward=self._reward(last_w),
            converged=self.converged,
        )

    def state_dict(self) -> dict[str, Any]:
        return {
            "policies": torch.stack(self.policies),
            "feature_expectations": torch.stack(self.feature_expectations),
            "mu_bar": self.mu_bar,
            "mixture_weights": self.mixture_weights,
            "margins": torch.tensor(self.margins, dtype=torch.float64),
            "weights": torch.stack(self.weights)
            if self.weights
            else torch.zeros(0, self.mdp.feature_dim, device=self.mdp.device),
            "converged": self.converged,
        }

    def load_state_dict(self, state: dict[str, Any]) -> None:
        """Restore, onto the MDP's device (a checkpoint restored on the CPU resumes a GPU run, and vice versa)."""
        device = self.mdp.device
        self.policies = list(state["policies"].to(device).unbind(0))
        self.feature_expectations = list(state["feature_expectations"].to(device).unbind(0))
        self.mu_bar = state["mu_bar"].to(device).clone()
        self.mixture_weights = state["mixture_weights"].to(device).clone()
        self.margins = [float(m) for m in state["margins"]]
        self.weights = list(state["weights"].to(device=device, dtype=self.mdp.dtype).unbind(0))
        self.converged = bool(state["converged"])


def apprenticeship_learning(
    mdp: FiniteMDP,
    demos: Demonstrations | Tensor,
    *,
    num_iterations: int = 50,
    epsilon: float = 1e-3,
    progress: bool = False,
) -> ApprenticeshipResult:
    """Projection-method apprenticeship learning from demonstrations or expert feature expectations ``(d,)``."""
    mu_e = demos.validate_for(mdp).feature_expectations(mdp) if isinstance(demos, Demonstrations) else demos
    return ProjectionApprenticeship(mdp, mu_e, epsilon=epsilon).fit(num_iterations, progress=progress)
