"""Exact solvers for :class:`~torchrl_irl.tabular.FiniteMDP`: (soft) value iteration, policy evaluation,
visitation frequencies and rollouts.

Every pass is vectorised over states and actions (one gather + one small matrix product per step, see
:mod:`torchrl_irl.tabular.mdp`); the only Python loop is over time steps (or fixed-point iterations).

Conventions. A trajectory of horizon ``T`` is ``s_0, a_0, ..., s_{T-1}, a_{T-1}`` (the state reached by the last
action is not scored). Rewards are ``(S,)`` (state) or ``(S, A)`` (state-action). Policies are probabilities
``(S, A)`` (stationary) or ``(T, S, A)`` (time-varying, finite horizon). Visitations are *expected discounted
counts* ``D(s, a) = sum_t gamma^t Pr(s_t = s, a_t = a)``: they sum to ``sum_t gamma^t`` (``T`` when
``gamma = 1``); divide by that sum for the frequencies ``p(x) = (1/T) sum_t mu_t(x)`` of the lecture notes.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Literal

import torch
from torch import Tensor

from torchrl_irl.tabular.demos import Demonstrations
from torchrl_irl.tabular.mdp import FiniteMDP, action_major, exp, logsumexp

logger = logging.getLogger(__name__)

__all__ = [
    "SoftValueResult",
    "ValueResult",
    "check_policy",
    "expected_return",
    "policy_evaluation",
    "sample_trajectories",
    "soft_value_iteration",
    "soft_visitation",
    "state_action_visitation",
    "state_visitation",
    "uniform_policy",
    "value_iteration",
]

SoftVariant = Literal["causal", "maxent"]


def _default_tol(mdp: FiniteMDP) -> float:
    return 1e-10 if mdp.dtype == torch.float64 else 1e-5


@dataclass
class SoftValueResult:
    """Output of :func:`soft_value_iteration`.

    Attributes:
        log_policy_as: ``log pi_t(a|s)`` in the solvers' action-major layout, ``(T, A, S)`` for a finite horizon,
            ``(A, S)`` (stationary) otherwise; :attr:`log_policy` is the ``(T, S, A)`` / ``(S, A)`` view.
        values: soft values ``V_t(s)``, ``(T, S)`` or ``(S,)``.
        reward: the reward the values were computed for, ``(S,)`` or ``(S, A)``.
        variant: ``"causal"`` (Ziebart 2010) or ``"maxent"`` (Ziebart et al. 2008).
        num_iterations: backups done (``T``, or fixed-point iterations for an infinite horizon).
        converged: whether the infinite-horizon fixed point met ``tol`` (always ``True`` for finite ``T``).
    """

    log_policy_as: Tensor
    values: Tensor
    reward: Tensor
    variant: SoftVariant
    num_iterations: int
    converged: bool = True

    @property
    def log_policy(self) -> Tensor:
        """``log pi_t(a|s)``, ``(T, S, A)`` or ``(S, A)`` (a transposed view)."""
        return self.log_policy_as.transpose(-1, -2)

    @property
    def policy(self) -> Tensor:
        """``pi_t(a|s)``, ``(T, S, A)`` or ``(S, A)``, contiguous."""
        return exp(self.log_policy).contiguous()

    @property
    def initial_values(self) -> Tensor:
        """``V_0(s)``, ``(S,)``."""
        return self.values[0] if self.values.dim() == 2 else self.values

    def log_partition(self, mdp: FiniteMDP, start_distribution: Tensor | None = None) -> Tensor:
        """The term whose gradient is the expected visitation.

        * ``start_distribution=None``, ``"maxent"`` (Ziebart et al. 2008): ``log Z = log sum_s p0(s) exp V_0(s)``,
          the start state is part of the modelled trajectory.
        * otherwise ``sum_s q(s) V_0(s)`` with ``q`` the start distribution (default ``p0``): the model
          conditioned on ``s_0 ~ q`` (causal: the dual of Ziebart 2010; maxent: the conditional likelihood).
        """
        v0 = self.initial_values
        if start_distribution is None and self.variant == "maxent":
            return logsumexp(mdp.log_initial_distribution + v0, 0)
        q = mdp.initial_distribution if start_distribution is None else start_distribution
        return q @ v0


@dataclass
class ValueResult:
    """Output of :func:`value_iteration`: ``values`` ``(T, S)`` / ``(S,)``, greedy one-hot ``policy``
    ``(T, S, A)`` / ``(S, A)``, and whether the infinite-horizon fixed point ``converged``."""

    values: Tensor
    policy: Tensor
    num_iterations: int
    converged: bool = True

    @property
    def initial_values(self) -> Tensor:
        return self.values[0] if self.values.dim() == 2 else self.values


def _buffer(
    workspace: dict[str, Tensor] | None, name: str, shape: tuple[int, ...], dtype: torch.dtype, device: torch.device
) -> Tensor:
    if workspace is None:
        return torch.empty(shape, dtype=dtype, device=device)
    buf = workspace.get(name)
    if buf is None or tuple(buf.shape) != shape or buf.dtype != dtype or buf.device != device:
        buf = torch.empty(shape, dtype=dtype, device=device)
        workspace[name] = buf
    return buf


def check_variant(mdp: FiniteMDP, variant: str) -> None:
    if variant not in ("causal", "maxent"):
        raise ValueError(
            f"variant: expected 'causal' (maximum causal entropy, Ziebart 2010) or 'maxent' (Ziebart et al. 2008), "
            f"got {variant!r}."
        )
    if variant == "maxent" and (mdp.horizon is None or mdp.discount != 1.0):
        raise ValueError(
            f"variant: 'maxent' (Ziebart et al. 2008, p(tau) proportional to exp R(tau)) is defined for a finite, "
            f"undiscounted horizon; got horizon={mdp.horizon}, discount={mdp.discount}. Fix: use variant='causal' "
            "(soft value iteration handles discounting), or a finite horizon with discount=1."
        )


def soft_value_iteration(
    mdp: FiniteMDP,
    reward: Tensor,
    *,
    variant: SoftVariant = "causal",
    tol: float | None = None,
    max_iterations: int = 10_000,
    workspace: dict[str, Tensor] | None = None,
) -> SoftValueResult:
    """Soft (MaxEnt) value iteration in log space: the backward pass of MaxEnt IRL.

    ``variant="causal"`` -- maximum causal entropy (Ziebart 2010, Ch. 6; Ziebart, Bagnell & Dey 2010)::

        Q_t(s,a) = r(s,a) + gamma * sum_s' p(s'|s,a) V_{t+1}(s'),   V_t(s) = logsumexp_a Q_t(s,a),   V_T = 0

    ``variant="maxent"`` -- Ziebart et al. 2008 (AAAI), the partition function of ``p(tau) ~ exp R(tau)``::

        Q_t(s,a) = r(s,a) + log sum_s' p(s'|s,a) exp V_{t+1}(s')    (a logsumexp over successor slots)

    In both, ``pi_t(a|s) = exp(Q_t(s,a) - V_t(s))``. The two coincide for deterministic dynamics; with
    stochastic dynamics the 2008 model is optimistic about transitions (Ziebart 2010). For ``horizon=None`` the
    causal recursion is iterated to its discounted fixed point (``|V_new - V|_inf < tol``).

    Args:
        mdp: the MDP.
        reward: ``(S,)`` or ``(S, A)``.

    Keyword Args:
        variant: ``"causal"`` or ``"maxent"`` (finite horizon, ``discount=1`` only).
        tol: fixed-point tolerance for ``horizon=None`` (default 1e-10 in float64, 1e-5 in float32).
        max_iterations: cap on fixed-point iterations for ``horizon=None``.
        workspace: a dict in which the ``(T, A, S)`` policy and ``(T, S)`` value buffers are kept and reused by
            the next call (the previous result is then overwritten). Reuse avoids page-faulting a fresh
            ``(T, A, S)`` buffer (262 MB at 256x256, T=100) on every IRL iteration.

    Returns:
        :class:`SoftValueResult`.

    Example:
        >>> from torchrl_irl.tabular import gridworld, soft_value_iteration
        >>> mdp = gridworld(4, horizon=6)
        >>> res = soft_value_iteration(mdp, mdp.reward)
        >>> tuple(res.log_policy.shape)
        (6, 16, 5)
    """
    check_variant(mdp, variant)
    reward = mdp.check_reward(reward)
    s, a = mdp.num_states, mdp.num_actions
    reward_as = action_major(reward)
    if mdp.horizon is not None:
        horizon = mdp.horizon
        log_policy = _buffer(workspace, "log_policy_as", (horizon, a, s), mdp.dtype, mdp.device)
        values = _buffer(workspace, "values", (horizon, s), mdp.dtype, mdp.device)
        for t in range(horizon - 1, -1, -1):
            if t == horizon - 1:
                q = reward_as.expand(a, s)  # Q_{T-1} = r: nothing follows the last action
            elif variant == "causal":
                q = mdp.backup_as(reward_as, values[t + 1], mdp.discount)
            else:
                q = mdp.log_backup_as(reward_as, values[t + 1])
            v = logsumexp(q, dim=0)
            values[t] = v
            torch.sub(q, v, out=log_policy[t])
        return SoftValueResult(log_policy, values, reward, variant, horizon, True)

    tol = _default_tol(mdp) if tol is None else tol
    v = torch.zeros(s, dtype=mdp.dtype, device=mdp.device)
    converged = False
    it, delta = 0, float("inf")
    for it in range(1, max_iterations + 1):  # noqa: B007 - `it` is reported below
        v_new = logsumexp(mdp.backup_as(reward_as, v, mdp.discount), dim=0)
        delta = float((v_new - v).abs().max())
        v = v_new
        if delta < tol:
            converged = True
            break
    if not converged:
        logger.warning(
            "soft_value_iteration: no fixed point after max_iterations=%d (last change %.3g > tol=%.3g); "
            "raise max_iterations or lower the discount.",
            max_iterations,
            delta,
            tol,
        )
    q = mdp.backup_as(reward_as, v, mdp.discount)
    v = logsumexp(q, dim=0)
    return SoftValueResult(q - v, v, reward, variant, it, converged)


def value_iteration(
    mdp: FiniteMDP,
    reward: Tensor,
    *,
    tol: float | None = None,
    max_iterations: int = 10_000,
) -> ValueResult:
    """Hard value iteration (Bellman optimality), finite horizon or discounted fixed point.

    ``Q_t(s,a) = r(s,a) + gamma sum_s' p(s'|s,a) V_{t+1}(s')``, ``V_t(s) = max_a Q_t(s,a)``, ``V_T = 0``; the
    returned policy is greedy (one-hot, ties to the lowest action index).

    Example:
        >>> from torchrl_irl.tabular import gridworld, value_iteration
        >>> mdp = gridworld(4, horizon=6)
        >>> res = value_iteration(mdp, mdp.reward)
        >>> bool(res.policy.sum(-1).eq(1).all())
        True
    """
    reward = mdp.check_reward(reward)
    s, a = mdp.num_states, mdp.num_actions
    reward_as = action_major(reward)
    eye = torch.eye(a, dtype=mdp.dtype, device=mdp.device)
    if mdp.horizon is not None:
        horizon = mdp.horizon
        values = torch.empty(horizon, s, dtype=mdp.dtype, device=mdp.device)
        actions = torch.empty(horizon, s, dtype=torch.long, device=mdp.device)
        for t in range(horizon - 1, -1, -1):
            q = reward_as.expand(a, s) if t == horizon - 1 else mdp.backup_as(reward_as, values[t + 1], mdp.discount)
            torch.max(q, dim=0, out=(values[t], actions[t]))
        return ValueResult(values, eye[actions], horizon, True)
    tol = _default_tol(mdp) if tol is None else tol
    v = torch.zeros(s, dtype=mdp.dtype, device=mdp.device)
    converged = False
    it, delta = 0, float("inf")
    for it in range(1, max_iterations + 1):  # noqa: B007
        v_new = mdp.backup_as(reward_as, v, mdp.discount).amax(0)
        delta = float((v_new - v).abs().max())
        v = v_new
        if delta < tol:
            converged = True
            break
    if not converged:
        logger.warning("value_iteration: not converged after %d iterations (change %.3g).", max_iterations, delta)
    v, arg = mdp.backup_as(reward_as, v, mdp.discount).max(0)
    return ValueResult(v, eye[arg], it, converged)


def uniform_policy(mdp: FiniteMDP) -> Tensor:
    """The uniformly random stationary policy ``(S, A)``."""
    return torch.full((mdp.num_states, mdp.num_actions), 1.0 / mdp.num_actions, dtype=mdp.dtype, device=mdp.device)


def check_policy(mdp: FiniteMDP, policy: Tensor, name: str = "policy") -> Tensor:
    """Validate a stationary ``(S, A)`` or time-varying ``(T, S, A)`` policy and cast it to the MDP dtype."""
    s, a = mdp.num_states, mdp.num_actions
    if not isinstance(policy, Tensor) or not policy.is_floating_point():
        raise TypeError(f"{name}: expected a floating tensor of action probabilities, got {type(policy).__name__}.")
    ok = tuple(policy.shape[-2:]) == (s, a) and policy.dim() in (2, 3)
    if policy.dim() == 3:
        if mdp.horizon is None:
            raise ValueError(
                f"{name}: a time-varying policy {tuple(policy.shape)} needs a finite horizon; the MDP has horizon=None."
                " Fix: pass a stationary (num_states, num_actions) policy."
            )
        ok = ok and policy.shape[0] == mdp.horizon
    if not ok:
        raise ValueError(
            f"{name}: expected shape (num_states, num_actions) = ({s}, {a}) or (horizon, {s}, {a}) with horizon="
            f"{mdp.horizon}, got {tuple(policy.shape)}. Fix: one distribution over actions per state (and step)."
        )
    policy = policy.to(mdp.dtype)
    atol = 1e-6 if mdp.dtype == torch.float64 else 1e-4
    if (policy < 0).any() or ((policy.sum(-1) - 1).abs() > atol).any():
        raise ValueError(
            f"{name}: rows must be probability distributions over actions (non-negative, sum 1); max row-sum "
            f"error {float((policy.sum(-1) - 1).abs().max()):.3g}. Fix: softmax the logits or renormalise."
        )
    return policy


def policy_evaluation(
    mdp: FiniteMDP,
    policy: Tensor,
    reward: Tensor,
    *,
    tol: float | None = None,
    max_iterations: int = 100_000,
) -> Tensor:
    """Exact policy evaluation: ``V_t(s) = sum_a pi_t(a|s) [r(s,a) + gamma sum_s' p(s'|s,a) V_{t+1}(s')]``.

    Returns ``(T, S)`` values for a finite horizon, or the discounted fixed point ``(S,)``.
    """
    policy_as = check_policy(mdp, policy).transpose(-1, -2)
    reward_as = action_major(mdp.check_reward(reward))
    s, a = mdp.num_states, mdp.num_actions
    if mdp.horizon is not None:
        horizon = mdp.horizon
        values = torch.empty(horizon, s, dtype=mdp.dtype, device=mdp.device)
        for t in range(horizon - 1, -1, -1):
            pi = policy_as[t] if policy_as.dim() == 3 else policy_as
            q = reward_as.expand(a, s) if t == horizon - 1 else mdp.backup_as(reward_as, values[t + 1], mdp.discount)
            torch.sum(pi * q, 0, out=values[t])
        return values
    tol = _default_tol(mdp) if tol is None else tol
    v = torch.zeros(s, dtype=mdp.dtype, device=mdp.device)
    delta = float("inf")
    for _ in range(max_iterations):
        v_new = (policy_as * mdp.backup_as(reward_as, v, mdp.discount)).sum(0)
        delta = float((v_new - v).abs().max())
        v = v_new
        if delta < tol:
            return v
    logger.warning("policy_evaluation: not converged after %d iterations (change %.3g).", max_iterations, delta)
    return v


def expected_return(mdp: FiniteMDP, policy: Tensor, reward: Tensor) -> float:
    """``E_{s_0 ~ p0}[V^pi_0(s_0)]``: the expected (discounted) return of ``policy`` under ``reward``."""
    values = policy_evaluation(mdp, policy, reward)
    v0 = values[0] if values.dim() == 2 else values
    return float(mdp.initial_distribution @ v0)


def _infinite_num_steps(mdp: FiniteMDP, tol: float) -> int:
    # remaining discounted mass after n steps is gamma^n / (1 - gamma) < tol
    return max(1, math.ceil(math.log(tol * (1 - mdp.discount)) / math.log(mdp.discount)))


def _forward(
    mdp: FiniteMDP,
    policy_at: Callable[[int], Tensor],
    num_steps: int,
    *,
    per_step: bool,
    push: Callable[[int, Tensor], Tensor] | None = None,
    mu0: Tensor | None = None,
) -> Tensor:
    """Forward pass ``mu_{t+1}(s') = sum_{s,a} mu_t(s) pi_t(a|s) p(s'|s,a)``, action-major.

    ``policy_at(t)`` returns ``pi_t`` as ``(A, S)``. Returns ``sum_t gamma^t mu_t pi_t`` as ``(S, A)`` (or each
    term, ``(T, S, A)``, with ``per_step``).
    """
    s, a = mdp.num_states, mdp.num_actions
    mu = mdp.initial_distribution if mu0 is None else mu0
    out = (
        torch.empty(num_steps, a, s, dtype=mdp.dtype, device=mdp.device)
        if per_step
        else torch.zeros(a, s, dtype=mdp.dtype, device=mdp.device)
    )
    weight = 1.0
    for t in range(num_steps):
        d = policy_at(t) * mu  # (A, S): mu_t(s) pi_t(a|s)
        if per_step:
            out[t] = d
        else:
            out.add_(d, alpha=weight)
        if t < num_steps - 1:
            mu = mdp.push_forward_as(d) if push is None else push(t, d)
        weight *= mdp.discount
    if per_step:
        out *= mdp.time_weights(num_steps).view(-1, 1, 1)
    return out.transpose(-1, -2)


def state_action_visitation(
    mdp: FiniteMDP,
    policy: Tensor,
    *,
    per_step: bool = False,
    tol: float | None = None,
) -> Tensor:
    """Expected discounted state-action visitation ``D(s,a) = sum_t gamma^t mu_t(s) pi_t(a|s)`` by DP.

    The forward pass of MaxEnt IRL (Ziebart et al. 2008, Algorithm 1; lecture notes)::

        mu_0 = p0,   mu_{t+1}(s') = sum_{s,a} mu_t(s) pi_t(a|s) p(s'|s,a)

    Args:
        mdp: the MDP.
        policy: ``(S, A)`` or ``(T, S, A)`` action probabilities.

    Keyword Args:
        per_step: return ``(T, S, A)`` (each ``gamma^t mu_t(s) pi_t(a|s)``) instead of the sum over ``t``.
        tol: for ``horizon=None``, stop when the remaining discounted mass ``gamma^t / (1 - gamma) < tol``.

    Returns:
        ``(S, A)`` (or ``(T, S, A)``) expected discounted counts; they sum to ``sum_t gamma^t``.

    Example:
        >>> from torchrl_irl.tabular import gridworld, state_action_visitation, uniform_policy
        >>> mdp = gridworld(3, horizon=4)
        >>> round(float(state_action_visitation(mdp, uniform_policy(mdp)).sum()), 6)
        4.0
    """
    policy_as = check_policy(mdp, policy).transpose(-1, -2).contiguous()
    if mdp.horizon is None:
        if per_step:
            raise ValueError("per_step: needs a finite horizon (the MDP has horizon=None). Fix: per_step=False.")
        num_steps = _infinite_num_steps(mdp, _default_tol(mdp) if tol is None else tol)
    else:
        num_steps = mdp.horizon
    if policy_as.dim() == 3:
        return _forward(mdp, lambda t: policy_as[t], num_steps, per_step=per_step)
    return _forward(mdp, lambda t: policy_as, num_steps, per_step=per_step)


def state_visitation(mdp: FiniteMDP, policy: Tensor, **kwargs) -> Tensor:
    """Expected discounted state visitation ``(S,)`` (or ``(T, S)`` with ``per_step=True``)."""
    return state_action_visitation(mdp, policy, **kwargs).sum(-1)


def soft_visitation(
    mdp: FiniteMDP,
    result: SoftValueResult,
    *,
    start_distribution: Tensor | None = None,
    tol: float | None = None,
) -> Tensor:
    """Expected state-action visitation under the MaxEnt trajectory distribution of ``result``; ``(S, A)``.

    This is the gradient of :meth:`SoftValueResult.log_partition` with respect to ``r(s,a)``, i.e. the model
    side of the MaxEnt IRL gradient (checked against finite differences in the tests).

    * ``causal``: the forward pass with ``pi_t`` and the true dynamics from ``s_0 ~ start_distribution``
      (default ``p0``).
    * ``maxent``: under ``p(tau) ~ p0(s_0) prod_t p(s_{t+1}|s_t,a_t) exp R(tau)`` the successor is drawn from the
      *tilted* dynamics ``p(s'|s,a) exp V_{t+1}(s') / sum_s'' p(s''|s,a) exp V_{t+1}(s'')`` (a softmax over
      successor slots, in log space), and -- unless ``start_distribution`` conditions on the start state -- the
      start state from ``p0(s) exp V_0(s) / Z``. Ziebart et al. 2008's Algorithm 1 pushes ``pi_t`` through the
      *untilted* dynamics, which is exact only for deterministic transitions; the tilted ones make the gradient
      exactly that of ``log Z``.

    Args:
        mdp: the MDP.
        result: a backward pass from :func:`soft_value_iteration`.

    Keyword Args:
        start_distribution: condition on ``s_0 ~ start_distribution`` ``(S,)`` (e.g. the demos' start states).
        tol: remaining-mass tolerance for ``horizon=None``.
    """
    log_pi = result.log_policy_as
    mu0 = start_distribution
    if result.variant == "causal":
        if log_pi.dim() == 3:
            return _forward(mdp, lambda t: exp(log_pi[t]), mdp.horizon, per_step=False, mu0=mu0)
        num_steps = _infinite_num_steps(mdp, _default_tol(mdp) if tol is None else tol)
        pi = exp(log_pi)
        return _forward(mdp, lambda t: pi, num_steps, per_step=False, mu0=mu0)

    def tilted_push(t: int, d: Tensor) -> Tensor:
        return mdp.tilted_push_forward_as(d, result.values[t + 1])

    if mu0 is None:
        logits0 = mdp.log_initial_distribution + result.values[0]
        mu0 = exp(logits0 - logsumexp(logits0, 0))
    return _forward(mdp, lambda t: exp(log_pi[t]), mdp.horizon, per_step=False, push=tilted_push, mu0=mu0)


@torch.no_grad()
def sample_trajectories(
    mdp: FiniteMDP,
    policy: Tensor,
    num_trajectories: int,
    *,
    num_steps: int | None = None,
    generator: torch.Generator | None = None,
) -> Demonstrations:
    """Roll ``policy`` out in ``mdp`` (vectorised over trajectories) and return :class:`Demonstrations`.

    ``s_0 ~ p0``, ``a_t ~ pi_t(.|s_t)``, ``s_{t+1} ~ p(.|s_t, a_t)``, for ``num_steps`` (default: the horizon).

    Example:
        >>> import torch
        >>> from torchrl_irl.tabular import gridworld, sample_trajectories, value_iteration
        >>> mdp = gridworld(4, horizon=6)
        >>> demos = sample_trajectories(mdp, value_iteration(mdp, mdp.reward).policy, 8,
        ...                             generator=torch.Generator().manual_seed(0))
        >>> tuple(demos.states.shape)
        (8, 6)
    """
    if isinstance(num_trajectories, bool) or not isinstance(num_trajectories, int) or num_trajectories < 1:
        raise ValueError(f"num_trajectories: expected a positive int, got {num_trajectories!r}.")
    policy = check_policy(mdp, policy)
    steps = num_steps if num_steps is not None else mdp.horizon
    if steps is None or steps < 1:
        raise ValueError(
            f"num_steps: expected a positive int (required when the MDP has horizon=None), got {num_steps!r}. "
            "Fix: pass num_steps=T."
        )
    if policy.dim() == 3 and steps > policy.shape[0]:
        raise ValueError(f"num_steps: {steps} exceeds the time-varying policy's {policy.shape[0]} steps.")
    n = num_trajectories
    states = torch.empty(n, steps, dtype=torch.long)
    actions = torch.empty(n, steps, dtype=torch.long)
    s = torch.multinomial(mdp.initial_distribution, n, replacement=True, generator=generator)
    for t in range(steps):
        pi = policy[t] if policy.dim() == 3 else policy
        a = torch.multinomial(pi[s], 1, generator=generator).squeeze(-1)
        states[:, t], actions[:, t] = s, a
        s = mdp.sample_next(s, a, generator)
    return Demonstrations(states, actions, final_states=s)
