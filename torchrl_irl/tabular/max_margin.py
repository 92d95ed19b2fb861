"""Apprenticeship learning via inverse RL, max-margin form (Abbeel & Ng 2004, ICML, Sec. 3), solved exactly.

With feature expectations ``mu^(j) = mu(pi^(j))`` of the policies found so far and the expert's ``mu_E``, the
max-margin step is the quadratic programme::

    t^(i) = max_{t, w : ||w||_2 <= 1}  t   s.t.  w . mu_E >= w . mu^(j) + t   for j = 0 .. i-1

and ``pi^(i)`` is the optimal policy for ``r = w^(i) . phi``; the loop stops when ``t^(i) <= epsilon``.

Note:
    The programme is the distance from ``mu_E`` to the convex hull of ``{mu^(j)}``: with ``d_j = mu_E - mu^(j)``,
    ``max_{||w||<=1} min_j w . d_j = ||p*||`` for ``p*`` the point of ``conv{d_j}`` nearest the origin (minimax
    over the simplex), ``w = p* / ||p*||``, and the coefficients of ``p*`` are the mixture ``lambda`` whose
    feature expectations ``sum_j lambda_j mu^(j)`` are closest to the expert's -- the second QP Abbeel & Ng solve
    to pick the final policy. So one exact solver gives the margin, the reward weights and the mixture:
    :func:`min_norm_point`, Wolfe's (1976) active-set method, which ends in finitely many steps with the exact
    minimiser (up to float64 rounding). The projection method
    (:class:`~torchrl_irl.tabular.apprenticeship.ProjectionApprenticeship`) approximates the same distance by one
    line search per iteration; here the margin is exact at every iteration and never increases (the hull only
    grows).
"""

from __future__ import annotations

import logging
from dataclasses import dataclass
from typing import Any

import torch
from torch import Tensor
from tqdm.auto import tqdm

from torchrl_irl.tabular.apprenticeship import ApprenticeshipResult, check_expert_feature_expectations, initial_policy
from torchrl_irl.tabular.demos import Demonstrations
from torchrl_irl.tabular.mdp import FiniteMDP
from torchrl_irl.tabular.solvers import state_action_visitation, value_iteration

logger = logging.getLogger(__name__)

__all__ = ["MaxMarginApprenticeship", "MinNormPoint", "max_margin_apprenticeship", "min_norm_point"]


@dataclass
class MinNormPoint:
    """The point of a convex hull nearest the origin.

    Attributes:
        point: ``p* = weights @ points``, ``(d,)``.
        weights: convex coefficients over the input points (non-negative, sum 1; zero off the active set), ``(n,)``.
        distance: ``||p*||_2``.
        iterations: major cycles Wolfe's method ran.
    """

    point: Tensor
    weights: Tensor
    distance: float
    iterations: int


def _affine_minimiser(points: Tensor) -> Tensor:
    """Coefficients ``a`` (sum 1) of the point of the affine hull of ``points`` (rows) nearest the origin."""
    n = points.shape[0]
    gram = points @ points.T
    kkt = torch.zeros(n + 1, n + 1, dtype=points.dtype, device=points.device)
    kkt[:n, :n] = gram
    kkt[:n, n] = 1.0
    kkt[n, :n] = 1.0
    rhs = torch.zeros(n + 1, dtype=points.dtype, device=points.device)
    rhs[n] = 1.0
    return torch.linalg.lstsq(kkt, rhs.unsqueeze(-1)).solution.squeeze(-1)[:n]


def min_norm_point(points: Tensor, *, tol: float = 1e-12, max_iterations: int = 1000) -> MinNormPoint:
    """Wolfe's (1976) exact active-set method for the point of ``conv(points)`` nearest the origin (float64).

    Args:
        points: ``(n, d)``, one point per row, finite.

    Keyword Args:
        tol: relative tolerance of the optimality test and of dropping a coefficient.
        max_iterations: bound on major cycles (Wolfe's method ends in finitely many; this guards rounding loops).

    Raises:
        ValueError: an empty or non-2-D ``points``, or non-finite values.

    Example:
        >>> import torch
        >>> res = min_norm_point(torch.tensor([[1.0, 0.0], [0.0, 1.0]]))
        >>> [round(v, 6) for v in res.point.tolist()], round(res.distance, 6)
        ([0.5, 0.5], 0.707107)
    """
    if points.dim() != 2 or points.shape[0] == 0:
        raise ValueError(f"points: expected a non-empty (n, d) tensor, got shape {tuple(points.shape)}.")
    if not torch.isfinite(points).all():
        raise ValueError("points: expected finite values (a feature expectation is NaN or inf).")
    p = points.to(torch.float64)
    n = p.shape[0]
    scale = float((p * p).sum(-1).max()) or 1.0
    active = [int((p * p).sum(-1).argmin())]
    lam = torch.ones(1, dtype=torch.float64, device=p.device)
    x = p[active[0]].clone()
    iterations = 0
    while iterations < max_iterations:
        iterations += 1
        j = int((p @ x).argmin())
        # Wolfe's optimality test: no point lies beyond the plane through x normal to x
        if float(x @ x) - float(p[j] @ x) <= tol * scale or j in active:
            break
        active.append(j)
        lam = torch.cat([lam, lam.new_zeros(1)])
        while True:  # minor cycle: move to the affine minimiser of the active set, dropping points on the way
            alpha = _affine_minimiser(p[active])
            if bool((alpha > tol).all()):
                lam = alpha
                break
            neg = alpha <= tol
            theta = float((lam[neg] / (lam[neg] - alpha[neg])).min().clamp(0.0, 1.0))
            lam = theta * alpha + (1.0 - theta) * lam
            keep = lam > tol
            active = [a for a, k in zip(active, keep.tolist(), strict=True) if k]
            lam = lam[keep] / lam[keep].sum()
        x = lam @ p[active]
    else:
        logger.warning("min_norm_point: %d major cycles without meeting the optimality test", max_iterations)
    weights = torch.zeros(n, dtype=torch.float64, device=p.device)
    weights[active] = lam
    point = weights @ p
    return MinNormPoint(point=point, weights=weights, distance=float(point.norm()), iterations=iterations)


class MaxMarginApprenticeship:
    """Abbeel & Ng (2004) max-margin method, one :meth:`step` per iteration (checkpointable).

    Each step solves the max-margin QP exactly (:func:`min_norm_point` on ``mu_E - mu^(j)``), stops if the
    margin is at most ``epsilon``, else adds the optimal policy for ``w . phi``. The result's
    ``mixture_weights`` are the QP's coefficients: the mixture of the policies found whose feature
    expectations are nearest the expert's.

    Args:
        mdp: the MDP (its ``reward`` is never read).
        expert_feature_expectations: ``mu_E`` ``(d,)``, e.g. ``demos.feature_expectations(mdp)``.

    Keyword Args:
        epsilon: stop when the margin ``t <= epsilon``.

    Example:
        >>> import torch
        >>> from torchrl_irl.tabular import MaxMarginApprenticeship, gridworld, sample_trajectories
        >>> from torchrl_irl.tabular import value_iteration
        >>> mdp = gridworld(4, horizon=8)
        >>> demos = sample_trajectories(mdp, value_iteration(mdp, mdp.reward).policy, 32,
        ...                             generator=torch.Generator().manual_seed(0))
        >>> res = MaxMarginApprenticeship(mdp, demos.feature_expectations(mdp)).fit(10)
        >>> bool(res.margins[-1] <= res.margins[0])
        True
    """

    def __init__(self, mdp: FiniteMDP, expert_feature_expectations: Tensor, *, epsilon: float = 1e-3) -> None:
        self.mdp = mdp
        self.mu_expert = check_expert_feature_expectations(mdp, expert_feature_expectations, epsilon)
        self.epsilon = float(epsilon)
        self.policies: list[Tensor] = [initial_policy(mdp)]
        self.feature_expectations: list[Tensor] = [self._mu(self.policies[0])]
        self.margins: list[float] = []
        self.gaps: list[float] = []  # ||mu_E - mu^(i)|| of each new policy
        self.weights: list[Tensor] = []
        self.mixture_weights = torch.ones(1, dtype=mdp.dtype, device=mdp.device)
        self.converged = False

    def _mu(self, policy: Tensor) -> Tensor:
        return self.mdp.feature_expectations(state_action_visitation(self.mdp, policy))

    def _solve(self) -> MinNormPoint:
        return min_norm_point(self.mu_expert.unsqueeze(0) - torch.stack(self.feature_expectations))

    @property
    def iteration(self) -> int:
        return len(self.margins)

    def step(self) -> dict[str, float]:
        """One max-margin iteration: ``margin`` (``t^(i)``) and ``gap`` (``||mu_E - mu^(i)||`` of the new policy)."""
        qp = self._solve()
        margin = qp.distance
        self.margins.append(margin)
        self.mixture_weights = qp.weights.to(self.mdp.dtype)
        if margin <= self.epsilon:
            self.converged = True
            return {"margin": margin, "gap": float("nan"), "qp_iterations": float(qp.iterations)}
        w = (qp.point / margin).to(self.mdp.dtype)
        policy = value_iteration(self.mdp, self.mdp.features @ w).policy
        mu = self._mu(policy)
        gap = float((self.mu_expert - mu).norm())
        self.policies.append(policy)
        self.feature_expectations.append(mu)
        self.weights.append(w)
        self.gaps.append(gap)
        return {"margin": margin, "gap": gap, "qp_iterations": float(qp.iterations)}

    def fit(self, num_iterations: int, *, progress: bool = False) -> ApprenticeshipResult:
        """Up to ``num_iterations`` steps (fewer if the margin reaches ``epsilon``), then the final mixture."""
        for _ in tqdm(range(num_iterations), desc="apprenticeship (max-margin)", disable=not progress):
            if self.converged:
                break
            self.step()
        return self.result()

    def result(self) -> ApprenticeshipResult:
        """The policies, the mixture nearest the expert over all of them, margins and reward weights."""
        qp = self._solve()  # the mixture over every policy found, the last one included
        lam = qp.weights.to(self.mdp.dtype)
        mus = torch.stack(self.feature_expectations)
        d = self.mdp.feature_dim
        weights = torch.stack(self.weights) if self.weights else mus.new_zeros(0, d)
        last_w = self.weights[-1] if self.weights else self.mu_expert - mus[0]
        return ApprenticeshipResult(
            policies=list(self.policies),
            mixture_weights=lam,
            margins=list(self.margins),
            weights=weights,
            feature_expectations=mus,
            mixture_feature_expectations=lam @ mus,
            reward=self.mdp.features @ last_w,
            converged=self.converged,
        )

    def state_dict(self) -> dict[str, Any]:
        d = self.mdp.feature_dim
        return {
            "policies": torch.stack(self.policies),
            "feature_expectations": torch.stack(self.feature_expectations),
            "margins": torch.tensor(self.margins, dtype=torch.float64),
            "gaps": torch.tensor(self.gaps, dtype=torch.float64),
            "weights": torch.stack(self.weights) if self.weights else torch.zeros(0, d, device=self.mdp.device),
            "mixture_weights": self.mixture_weights,
            "converged": self.converged,
        }

    def load_state_dict(self, state: dict[str, Any]) -> None:
        device = self.mdp.device
        self.policies = list(state["policies"].to(device).unbind(0))
        self.feature_expectations = list(state["feature_expectations"].to(device).unbind(0))
        self.margins = [float(m) for m in state["margins"]]
        self.gaps = [float(g) for g in state["gaps"]]
        self.weights = list(state["weights"].to(device=device, dtype=self.mdp.dtype).unbind(0))
        self.mixture_weights = state["mixture_weights"].to(device).clone()
        self.converged = bool(state["converged"])


def max_margin_apprenticeship(
    mdp: FiniteMDP,
    demos: Demonstrations | Tensor,
    *,
    num_iterations: int = 50,
    epsilon: float = 1e-3,
    progress: bool = False,
) -> ApprenticeshipResult:
    """Max-margin apprenticeship learning from demonstrations or expert feature expectations ``(d,)``."""
    mu_e = demos.validate_for(mdp).feature_expectations(mdp) if isinstance(demos, Demonstrations) else demos
    return MaxMarginApprenticeship(mdp, mu_e, epsilon=epsilon).fit(num_iterations, progress=progress)
