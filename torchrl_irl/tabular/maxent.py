"""MaxEnt IRL by dynamic programming: linear (Ziebart et al. 2008), maximum causal entropy (Ziebart 2010) and
Deep MaxEnt IRL (Wulfmeier, Ondruska & Posner 2016, arXiv:1507.04888).

All three maximise the same objective over a reward model ``r_psi`` evaluated on the MDP's features::

    J(psi) = sum_{s,a} D_D(s,a) r_psi(s,a) - log Z(psi)

where ``D_D`` is the demonstrations' (discounted) visitation averaged per trajectory and ``log Z`` is the
log-partition function of the backward pass (:meth:`SoftValueResult.log_partition`):
``log sum_s p0(s) exp V_0(s)`` for Ziebart et al. 2008 (``J`` is then the average demo log-likelihood up to a
constant), ``E_{p0}[V_0]`` for the causal variant (the dual of the maximum causal entropy problem). Its
gradient with respect to the reward *table* is the visitation gap::

    dJ / dr(s,a) = D_D(s,a) - D_psi(s,a)

computed by one backward pass (soft value iteration) and one forward pass (visitation DP). The chain rule
through the reward model is left to autograd: for a linear reward ``r = Phi theta`` it gives the familiar
``Phi^T (D_D - D_psi)`` = demo feature counts minus expected feature counts (lecture: "gradient = demo feature
counts - sum_x p(x) dr/dpsi"); for a network it is Wulfmeier et al.'s ``(mu_D - E[mu]) d r / d theta``.
"""

from __future__ import annotations

import logging
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any, Literal

import torch
from torch import Tensor, nn
from tqdm.auto import tqdm

from torchrl_irl.tabular.demos import Demonstrations
from torchrl_irl.tabular.mdp import FiniteMDP
from torchrl_irl.tabular.solvers import SoftValueResult, check_variant, soft_value_iteration, soft_visitation

logger = logging.getLogger(__name__)

__all__ = [
    "DeepReward",
    "LinearReward",
    "MaxEntGradient",
    "MaxEntIRL",
    "MaxEntResult",
    "deep_maxent_irl",
    "demo_visitation",
    "maxent_gradient",
    "maxent_irl",
]

Variant = Literal["causal", "maxent"]


class LinearReward(nn.Module):
    """Linear reward ``r_theta(s) = theta^T phi(s)`` (Ziebart et al. 2008; Abbeel & Ng 2004).

    Args:
        feature_dim: ``d``.

    Keyword Args:
        dtype: parameter dtype (match the MDP's).
    """

    def __init__(self, feature_dim: int, *, dtype: torch.dtype = torch.float64) -> None:
        super().__init__()
        self.weight = nn.Parameter(torch.zeros(feature_dim, dtype=dtype))

    def forward(self, features: Tensor) -> Tensor:
        return features @ self.weight


class DeepReward(nn.Module):
    """A fully connected reward network over state features (Deep MaxEnt IRL, Wulfmeier et al. 2016).

    ``r_theta(s) = MLP((phi(s) - m) / sd)``, with the standardisation ``m, sd`` frozen at construction (from the
    MDP's features with :meth:`for_mdp`), so objectworld distances and binary features train alike.

    Args:
        feature_dim: ``d``.
        hidden_sizes: widths of the hidden layers.

    Keyword Args:
        activation: hidden activation class.
        feature_mean, feature_std: standardisation (defaults 0 and 1).
        dtype: parameter dtype.

    Example:
        >>> from torchrl_irl.tabular import DeepReward, binaryworld
        >>> mdp = binaryworld(8)
        >>> net = DeepReward.for_mdp(mdp, hidden_sizes=(16, 16))
        >>> tuple(net(mdp.features).shape)
        (64,)
    """

    def __init__(
        self,
        feature_dim: int,
        hidden_sizes: Sequence[int] = (32, 32),
        *,
        activation: type[nn.Module] = nn.ReLU,
        feature_mean: Tensor | None = None,
        feature_std: Tensor | None = None,
        dtype: torch.dtype = torch.float64,
    ) -> None:
        super().__init__()
        layers: list[nn.Module] = []
        width = feature_dim
        for h in hidden_sizes:
            layers += [nn.Linear(width, int(h), dtype=dtype), activation()]
            width = int(h)
        layers.append(nn.Linear(width, 1, dtype=dtype))
        self.net = nn.Sequential(*layers)
        mean = torch.zeros(feature_dim, dtype=dtype) if feature_mean is None else feature_mean.to(dtype)
        std = torch.ones(feature_dim, dtype=dtype) if feature_std is None else feature_std.to(dtype)
        self.register_buffer("feature_mean", mean)
        self.register_buffer("feature_std", std)

    @classmethod
    def for_mdp(cls, mdp: FiniteMDP, hidden_sizes: Sequence[int] = (32, 32), **kwargs: Any) -> DeepReward:
        """A network sized for ``mdp.features`` with their per-feature mean/std (constant features: std 1)."""
        flat = mdp.features.reshape(-1, mdp.feature_dim)
        std = flat.std(0)
        std = torch.where(std > 0, std, torch.ones_like(std))
        return cls(mdp.feature_dim, hidden_sizes, feature_mean=flat.mean(0), feature_std=std, dtype=mdp.dtype, **kwargs)

    def forward(self, features: Tensor) -> Tensor:
        return self.net((features - self.feature_mean) / self.feature_std).squeeze(-1)


def demo_visitation(mdp: FiniteMDP, demos: Demonstrations | Tensor) -> Tensor:
    """The demonstrations' discounted visitation ``D_D`` per trajectory, ``(S, A)`` (or a given ``(S,)``/``(S, A)``).

    A tensor is taken as an exact visitation (e.g. an expert's, from
    :func:`~torchrl_irl.tabular.state_action_visitation`) and checked to carry ``sum_t gamma^t`` mass.
    """
    if isinstance(demos, Demonstrations):
        return demos.validate_for(mdp).state_action_visitation(mdp)
    if not isinstance(demos, Tensor):
        raise TypeError(
            f"demos: expected Demonstrations or a visitation tensor (S, A) / (S,), got {type(demos).__name__}. "
            "Fix: torchrl_irl.tabular.sample_trajectories(...) returns Demonstrations."
        )
    s, a = mdp.num_states, mdp.num_actions
    if tuple(demos.shape) not in ((s, a), (s,)):
        raise ValueError(
            f"demos: a visitation must have shape (num_states, num_actions) = ({s}, {a}) or ({s},), got "
            f"{tuple(demos.shape)}. Fix: pass Demonstrations, or state_action_visitation(mdp, expert_policy)."
        )
    if demos.dim() == 1 and mdp.state_action_features:
        raise ValueError(
            "demos: a state visitation (S,) cannot score state-action features (S, A, d). Fix: pass the "
            "state-action visitation (S, A)."
        )
    demos = demos.to(mdp.dtype)
    if (demos < 0).any():
        raise ValueError("demos: a visitation must be non-negative.")
    mass = float(demos.sum())
    if mdp.horizon is not None:
        expected = float(mdp.time_weights().sum())
        if abs(mass - expected) > 1e-6 * max(1.0, expected):
            raise ValueError(
                f"demos: a visitation for horizon={mdp.horizon}, discount={mdp.discount} must sum to sum_t gamma^t = "
                f"{expected:.6g}, got {mass:.6g}. Fix: average counts per trajectory (not totals), with gamma^t "
                "weights, over exactly `horizon` steps."
            )
    return demos


def _check_start(mdp: FiniteMDP, start: Tensor) -> Tensor:
    if not isinstance(start, Tensor) or tuple(start.shape) != (mdp.num_states,):
        raise ValueError(
            f"start_distribution: expected a probability vector of shape ({mdp.num_states},), got "
            f"{tuple(getattr(start, 'shape', ()))}. Fix: demos.start_distribution(mdp), or None for the MDP's p0."
        )
    start = start.to(mdp.dtype)
    if (start < 0).any() or abs(float(start.sum()) - 1.0) > 1e-6:
        raise ValueError(f"start_distribution: must be non-negative and sum to 1, got sum {float(start.sum()):.6g}.")
    return start


@dataclass
class MaxEntGradient:
    """One backward + forward pass: ``objective`` ``J``, ``reward_gradient`` ``dJ/dr`` (same shape as the
    reward), the model's ``expected_visitation`` ``(S, A)`` and the backward pass ``soft``."""

    objective: Tensor
    reward_gradient: Tensor
    expected_visitation: Tensor
    soft: SoftValueResult


def maxent_gradient(
    mdp: FiniteMDP,
    reward: Tensor,
    demo_visitation: Tensor,
    *,
    variant: Variant = "causal",
    start_distribution: Tensor | None = None,
    workspace: dict[str, Tensor] | None = None,
) -> MaxEntGradient:
    """MaxEnt IRL objective and its gradient with respect to the reward table (one DP iteration).

    ``J = <D_D, r> - log Z``, ``dJ/dr = D_D - D_r`` (see the module docstring), with the backward pass of
    :func:`~torchrl_irl.tabular.soft_value_iteration` and the forward pass of
    :func:`~torchrl_irl.tabular.soft_visitation`.

    Args:
        mdp: the MDP.
        reward: ``(S,)`` or ``(S, A)`` reward table (detached).
        demo_visitation: ``(S, A)`` (or ``(S,)`` for a state reward) from :func:`demo_visitation`.

    Keyword Args:
        variant: ``"causal"`` (Ziebart 2010) or ``"maxent"`` (Ziebart et al. 2008).
        start_distribution: condition the model on ``s_0 ~ start_distribution`` ``(S,)`` (e.g. the demos'
            empirical start states), so no reward is spent explaining where demonstrations begin; ``None`` uses
            the MDP's ``p0`` (and, for ``"maxent"``, models the start state as part of the trajectory).
        workspace: buffers reused across calls (see :func:`~torchrl_irl.tabular.soft_value_iteration`).
    """
    reward = mdp.check_reward(reward.detach())
    if start_distribution is not None:
        start_distribution = _check_start(mdp, start_distribution)
    soft = soft_value_iteration(mdp, reward, variant=variant, workspace=workspace)
    expected = soft_visitation(mdp, soft, start_distribution=start_distribution)
    demo = demo_visitation
    if reward.dim() == 1:
        demo_s = demo.sum(-1) if demo.dim() == 2 else demo
        grad = demo_s - expected.sum(-1)
        objective = demo_s @ reward - soft.log_partition(mdp, start_distribution)
    else:
        if demo.dim() != 2:
            raise ValueError("demo_visitation: a state-action reward (S, A) needs a state-action visitation (S, A).")
        grad = demo - expected
        objective = (demo * reward).sum() - soft.log_partition(mdp, start_distribution)
    return MaxEntGradient(objective, grad, expected, soft)


@dataclass
class MaxEntResult:
    """What :meth:`MaxEntIRL.fit` returns: the learned ``reward`` table, the trained ``reward_model``, the soft
    ``policy`` for it, and per-iteration ``history`` (``objective``, ``grad_norm``, ``visitation_l1``)."""

    reward: Tensor
    reward_model: nn.Module
    policy: Tensor
    history: dict[str, list[float]] = field(default_factory=dict)
    num_iterations: int = 0


class MaxEntIRL:
    """Gradient ascent on the MaxEnt IRL objective for any reward model over the MDP's features.

    ``LinearReward`` gives MaxEnt IRL (``variant="maxent"``: Ziebart et al. 2008; ``"causal"``: maximum causal
    entropy IRL, Ziebart 2010); ``DeepReward`` gives Deep MaxEnt IRL (Wulfmeier et al. 2016, Algorithm 1: the
    same DP, and ``(mu_D - E[mu])`` back-propagated through the network). Each :meth:`step`: ``r = model(Phi)``,
    backward + forward pass for ``dJ/dr``, then ``loss = -<dJ/dr, r>`` (so ``d loss / d psi = -dJ/dpsi``) and one
    optimiser step.

    Args:
        mdp: the MDP (its ``reward`` is never read).
        reward_model: maps ``mdp.features`` to a reward table; default :class:`LinearReward`.

    Keyword Args:
        variant: ``"causal"`` or ``"maxent"``.
        lr: learning rate.
        weight_decay: L2 penalty on the parameters (Wulfmeier et al. regularise the network with weight decay).
        reward_l2: penalty ``(reward_l2 / 2) sum_{s} r(s)^2`` on the reward *table*, i.e. ascent on
            ``J - reward_l2/2 ||r||^2``. With few demonstrations their visitation is usually not realisable by
            any policy, the MaxEnt dual is then unbounded and a flexible reward grows without limit; this
            keeps it bounded whatever the parameterisation.
        optimizer: ``"adam"`` or ``"sgd"`` (plain gradient ascent), or a callable ``params -> Optimizer``.
        start: ``"demos"`` conditions the model on the demonstrations' start states (their empirical
            distribution; the MDP's ``p0`` for an exact visitation tensor), as Ziebart et al.'s forward pass
            does; ``"mdp"`` uses the MDP's ``p0`` (for ``"maxent"`` the start state is then modelled too).

    Example:
        >>> import torch
        >>> from torchrl_irl.tabular import MaxEntIRL, objectworld, sample_trajectories, value_iteration
        >>> mdp = objectworld(8, horizon=10, seed=0)
        >>> expert = value_iteration(mdp, mdp.reward).policy
        >>> demos = sample_trajectories(mdp, expert, 16, generator=torch.Generator().manual_seed(0))
        >>> result = MaxEntIRL(mdp, variant="maxent", lr=0.1).fit(demos, num_iterations=5)
        >>> tuple(result.reward.shape)
        (64,)
    """

    def __init__(
        self,
        mdp: FiniteMDP,
        reward_model: nn.Module | None = None,
        *,
        variant: Variant = "causal",
        lr: float = 0.05,
        weight_decay: float = 0.0,
        optimizer: Literal["adam", "sgd"] | Callable[..., torch.optim.Optimizer] = "adam",
        start: Literal["demos", "mdp"] = "demos",
        reward_l2: float = 0.0,
    ) -> None:
        check_variant(mdp, variant)
        if reward_l2 < 0:
            raise ValueError(f"reward_l2: expected >= 0, got {reward_l2}.")
        self.reward_l2 = float(reward_l2)
        if start not in ("demos", "mdp"):
            raise ValueError(f"start: expected 'demos' or 'mdp', got {start!r}.")
        self.start = start
        self.mdp = mdp
        self.variant = variant
        self.reward_model = LinearReward(mdp.feature_dim, dtype=mdp.dtype) if reward_model is None else reward_model
        self.reward_model.to(mdp.device)  # beside the MDP (FiniteMDP.to(device=...)): the DP runs there
        with torch.no_grad():
            r = self.reward_model(mdp.features)
        mdp.check_reward(r, "reward_model(mdp.features)")
        params = [p for p in self.reward_model.parameters() if p.requires_grad]
        if not params:
            raise ValueError("reward_model: has no trainable parameters. Fix: pass an nn.Module with parameters.")
        if callable(optimizer) and not isinstance(optimizer, str):
            self.optimizer = optimizer(params)
        elif optimizer == "adam":
            self.optimizer = torch.optim.Adam(params, lr=lr, weight_decay=weight_decay)
        elif optimizer == "sgd":
            self.optimizer = torch.optim.SGD(params, lr=lr, weight_decay=weight_decay)
        else:
            raise ValueError(f"optimizer: expected 'adam', 'sgd' or a callable params -> Optimizer, got {optimizer!r}.")
        self.iteration = 0
        self._workspace: dict[str, Tensor] = {}

    def reward(self) -> Tensor:
        """The current reward table ``model(features)``, detached."""
        with torch.no_grad():
            return self.reward_model(self.mdp.features)

    def start_distribution(self, demos: Demonstrations | Tensor) -> Tensor | None:
        """The start distribution the model is conditioned on for ``demos`` (``None``: the MDP's own ``p0``)."""
        if self.start == "mdp":
            return None
        if isinstance(demos, Demonstrations):
            return demos.start_distribution(self.mdp)
        return self.mdp.initial_distribution

    def step(self, demo_stats: Demonstrations | Tensor, start_distribution: Tensor | None = None) -> dict[str, float]:
        """One MaxEnt IRL iteration; returns diagnostics (``objective``, ``grad_norm``, ``visitation_l1``).

        Args:
            demo_stats: a demo visitation from :func:`demo_visitation` (computed once, reused every step), or
                :class:`Demonstrations` (validated and counted on every call).
            start_distribution: see :func:`maxent_gradient`; with ``Demonstrations`` and ``None`` it is
                :meth:`start_distribution` of the demos.
        """
        if isinstance(demo_stats, Demonstrations):
            if start_distribution is None:
                start_distribution = self.start_distribution(demo_stats)
            demo_stats = demo_visitation(self.mdp, demo_stats)
        reward = self.reward_model(self.mdp.features)
        out = maxent_gradient(
            self.mdp,
            reward.detach(),
            demo_stats,
            variant=self.variant,
            start_distribution=start_distribution,
            workspace=self._workspace,
        )
        loss = -(out.reward_gradient * reward).sum()
        if self.reward_l2:
            loss = loss + 0.5 * self.reward_l2 * reward.square().sum()
        self.optimizer.zero_grad(set_to_none=True)
        loss.backward()
        self.optimizer.step()
        self.iteration += 1
        return {
            "objective": float(out.objective),
            "grad_norm": float(out.reward_gradient.norm()),
            "visitation_l1": float(out.reward_gradient.abs().sum()),
        }

    def fit(
        self,
        demos: Demonstrations | Tensor,
        num_iterations: int,
        *,
        progress: bool = False,
        callback: Callable[[int, dict[str, float]], None] | None = None,
    ) -> MaxEntResult:
        """Run ``num_iterations`` steps on ``demos`` (Demonstrations or an exact visitation).

        ``callback(iteration, diagnostics)`` runs after every step (logging, checkpointing).
        """
        if isinstance(num_iterations, bool) or not isinstance(num_iterations, int) or num_iterations < 0:
            raise ValueError(f"num_iterations: expected an int >= 0, got {num_iterations!r}.")
        stats = demo_visitation(self.mdp, demos)
        start = self.start_distribution(demos)
        history: dict[str, list[float]] = {}
        for _ in tqdm(range(num_iterations), desc=f"MaxEnt IRL ({self.variant})", disable=not progress):
            diag = self.step(stats, start)
            for k, v in diag.items():
                history.setdefault(k, []).append(v)
            if callback is not None:
                callback(self.iteration, diag)
        reward = self.reward()
        policy = soft_value_iteration(self.mdp, reward, variant=self.variant).policy
        return MaxEntResult(reward, self.reward_model, policy, history, self.iteration)

    def log_likelihood(self, demos: Demonstrations) -> float:
        """Average per-trajectory ``sum_t log pi_t(a_t|s_t)`` of ``demos`` under the current soft policy."""
        soft = soft_value_iteration(self.mdp, self.reward(), variant=self.variant)
        log_pi = soft.log_policy_as
        t = torch.arange(demos.length).expand(demos.num_demos, -1)
        if log_pi.dim() == 3:
            logp = log_pi[t, demos.actions, demos.states]
        else:
            logp = log_pi[demos.actions, demos.states]
        return float(logp.sum(1).mean())

    def state_dict(self) -> dict[str, Any]:
        """Reward model, optimiser and iteration counter (for :mod:`torchrl.checkpoint`)."""
        return {
            "reward_model": self.reward_model.state_dict(),
            "optimizer": self.optimizer.state_dict(),
            "iteration": self.iteration,
        }

    def load_state_dict(self, state: dict[str, Any]) -> None:
        self.reward_model.load_state_dict(state["reward_model"])
        self.optimizer.load_state_dict(state["optimizer"])
        self.iteration = int(state["iteration"])


def maxent_irl(
    mdp: FiniteMDP,
    demos: Demonstrations | Tensor,
    *,
    num_iterations: int = 100,
    variant: Variant = "maxent",
    lr: float = 0.05,
    weight_decay: float = 0.0,
    progress: bool = False,
) -> MaxEntResult:
    """Linear MaxEnt IRL (Ziebart et al. 2008 with ``variant="maxent"``, Ziebart 2010 with ``"causal"``)."""
    learner = MaxEntIRL(mdp, variant=variant, lr=lr, weight_decay=weight_decay)
    return learner.fit(demos, num_iterations, progress=progress)


def deep_maxent_irl(
    mdp: FiniteMDP,
    demos: Demonstrations | Tensor,
    *,
    hidden_sizes: Sequence[int] = (32, 32),
    num_iterations: int = 200,
    variant: Variant = "causal",
    lr: float = 1e-2,
    weight_decay: float = 1e-4,
    reward_l2: float = 1e-2,
    progress: bool = False,
) -> MaxEntResult:
    """Deep MaxEnt IRL (Wulfmeier et al. 2016, arXiv:1507.04888) with a :class:`DeepReward` network.

    ``reward_l2`` keeps the network's reward bounded when the demos' visitation is not realisable (see
    :class:`MaxEntIRL`); the defaults are those of ``recipes/maxent`` and the benchmark.
    """
    net = DeepReward.for_mdp(mdp, hidden_sizes)
    learner = MaxEntIRL(mdp, net, variant=variant, lr=lr, weight_decay=weight_decay, reward_l2=reward_l2)
    return learner.fit(demos, num_iterations, progress=progress)
