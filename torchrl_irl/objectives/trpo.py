"""Trust Region Policy Optimization as a TorchRL loss module.

Schulman, Levine, Moritz, Jordan, Abbeel (2015), *Trust Region Policy Optimization*, arXiv:1502.05477.
TorchRL ships PPO but no TRPO; :class:`TRPOLoss` fills that gap with the same TensorDict contract as
:class:`~torchrl.objectives.ClipPPOLoss` (same key names, advantages from a separate
:class:`~torchrl.objectives.value.GAE`), so a recipe can switch between the two policy optimisers.

TRPO maximises the importance-weighted surrogate under a trust region on the mean KL divergence,

.. math::

    \\max_\\theta\\; L(\\theta) = \\mathbb{E}_{s,a\\sim\\pi_{old}}\\Big[\\frac{\\pi_\\theta(a|s)}{\\pi_{old}(a|s)} A(s,a)\\Big]
    \\quad \\text{s.t.}\\quad \\bar D_{KL}(\\theta) = \\mathbb{E}_s\\big[D_{KL}(\\pi_{old}(\\cdot|s)\\,\\|\\,\\pi_\\theta(\\cdot|s))\\big]
    \\le \\delta,

by one natural-gradient step per batch: :math:`g = \\nabla_\\theta L`, :math:`s \\approx (F + \\lambda I)^{-1} g` by
conjugate gradient with Fisher-vector products :math:`Fv = \\nabla_\\theta\\big((\\nabla_\\theta \\bar D_{KL})^\\top v\\big)`
(double back-propagation through the analytic mean KL), the step :math:`\\beta s` with
:math:`\\beta = \\sqrt{2\\delta / s^\\top (F+\\lambda I) s}`, then a backtracking line search on
:math:`\\theta_{old} + c^i \\beta s` that accepts the first fraction whose surrogate improves and whose mean KL is
at most :math:`\\delta`, and restores :math:`\\theta_{old}` bitwise when none does.

A hand-written TorchRL loop (``Collector`` → ``GAE`` → TRPO step → value fit)::

    import torch
    from torchrl.collectors import Collector
    from torchrl.objectives.value import GAE

    from torchrl_irl.envs import make_env
    from torchrl_irl.networks import make_actor, make_value
    from torchrl_irl.objectives.trpo import TRPOLoss

    torch.manual_seed(0)
    env = make_env("Pendulum-v1", seed=0)
    actor = make_actor(env.action_spec, 3, hidden_sizes=(64, 64), activation="tanh", state_dependent_scale=False)
    critic = make_value(3, hidden_sizes=(64, 64))
    loss = TRPOLoss(actor, critic, max_kl=0.01)
    gae = GAE(gamma=0.99, lmbda=0.97, value_network=critic, average_gae=False)
    critic_optim = torch.optim.Adam(critic.parameters(), lr=1e-3)
    collector = Collector(env, actor, frames_per_batch=1000, total_frames=2000)
    for batch in collector:
        with torch.no_grad():
            gae(batch)  # writes "advantage" and "value_target" (bootstraps on truncation only)
        info = loss.policy_step(batch)  # KL-constrained natural-gradient step on the actor, in place
        flat = batch.reshape(-1)
        for _ in range(5):  # the value function is fitted separately, by the caller's optimiser
            for idx in torch.randperm(flat.numel()).split(64):
                critic_optim.zero_grad()
                loss.loss_critic(flat[idx]).backward()
                critic_optim.step()
    collector.shutdown()

The collector holds the same actor module, so the updated weights are used for the next batch without a copy
(on other devices, call ``collector.update_policy_weights_()`` after the step).

As the policy optimiser of an adversarial recipe (GAIL, AIRL), the loop is the same once the learned reward has
been written into ``("next", "reward")``: ``gae(batch)`` → ``loss.policy_step(batch)`` → a few epochs of
``loss.loss_critic(minibatch)`` with the critic's optimiser. The keys are those of
:class:`~torchrl.objectives.ClipPPOLoss` (``advantage``, ``value_target``, ``value``, ``sample_log_prob``,
``action``), so one ``GAE`` instance serves both optimisers.

The numerics it steps with (flat gradients, Fisher-vector products by double back-propagation and in closed
form, conjugate gradient) are in :mod:`torchrl_irl.objectives.natural_gradient` and re-exported here.
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass
from typing import Literal

import torch
from tensordict import TensorDict, TensorDictBase, TensorDictParams
from tensordict.nn import ProbabilisticTensorDictSequential, TensorDictModule
from tensordict.utils import NestedKey
from torch import distributions as D
from torchrl.objectives.common import LossModule
from torchrl.objectives.utils import distance_loss

from torchrl_irl.modules import TensorActor, analytic_entropy, analytic_kl
from torchrl_irl.objectives.natural_gradient import (
    ConjugateGradientResult,
    GaussNewtonFisher,
    conjugate_gradient,
    fisher_vector_product,
    flat_grad,
)

logger = logging.getLogger(__name__)

__all__ = [
    "ConjugateGradientResult",
    "GaussNewtonFisher",
    "TRPOLoss",
    "conjugate_gradient",
    "fisher_vector_product",
    "flat_grad",
]


# --------------------------------------------------------------------------------------------------------------
# The loss module
# --------------------------------------------------------------------------------------------------------------


class TRPOLoss(LossModule):
    """TRPO (Schulman et al. 2015, arXiv:1502.05477): a KL-constrained natural-gradient policy step.

    Why 13 parameters: TorchRL's convention for a loss, every option a keyword argument of the constructor (configs mirror them).

    Unlike PPO, the policy is not trained by backpropagating a loss into an optimiser: :meth:`policy_step`
    changes the actor's parameters in place (conjugate gradient on Fisher-vector products, then a backtracking
    line search). The value function is fitted separately by the caller's optimiser on ``loss_critic``.

    Surrogate (maximised; with ``normalize_advantage`` the advantages are standardised over the batch first):

    .. math::

        L(\\theta) = \\frac{1}{N}\\sum_i \\exp\\big(\\log\\pi_\\theta(a_i|s_i) - \\log\\pi_{old}(a_i|s_i)\\big) \\hat A_i
        + c_H\\, \\frac{1}{N}\\sum_i H[\\pi_\\theta(\\cdot|s_i)],

    constrained by the mean analytic KL :math:`\\frac1N\\sum_i D_{KL}(\\pi_{old}(\\cdot|s_i)\\|\\pi_\\theta(\\cdot|s_i)) \\le`
    ``max_kl``. :math:`\\log\\pi_{old}` is the log-probability recorded at collection time; the old *distribution*
    for the KL is recomputed, frozen, from the actor at the start of :meth:`policy_step` (equal to the
    collection-time policy in an on-policy loop). Critic loss:
    :math:`(V_\\phi(s) - \\text{value\\_target})^2` (``loss_critic_type``).

    Args:
        actor_network: a TorchRL probabilistic actor (``ProbabilisticActor``); any distribution with a closed-form
            KL (``Normal``/``IndependentNormal``, ``Categorical``, ``OneHotCategorical``) or a ``TanhNormal``.
        critic_network: a value network writing ``state_value`` (``ValueOperator``). It must not share parameters
            with the actor (TRPO's step and the value fit would fight over them).

    Keyword Args:
        max_kl: the trust-region radius :math:`\\delta` on the mean KL. Default ``0.01``.
        damping: :math:`\\lambda` in :math:`(F + \\lambda I)`. Default ``0.1``.
        cg_iters: conjugate-gradient iterations (Fisher-vector products). Default ``10``.
        cg_residual_tol: stop CG when the squared residual :math:`r^\\top r` is below this. Default ``1e-10``.
        backtrack_iters: line-search trials, fractions ``backtrack_coeff**i`` for ``i = 0..backtrack_iters-1``.
            Default ``10``.
        backtrack_coeff: line-search shrink factor in ``(0, 1)``. Default ``0.8``.
        entropy_coeff: :math:`c_H`, weight of the entropy bonus in the surrogate. Default ``0.0``.
        normalize_advantage: standardise advantages over the batch (skipped for a single sample, where the
            standard deviation is undefined). Default ``True``.
        loss_critic_type: ``"l2"``, ``"l1"`` or ``"smooth_l1"``. Default ``"l2"``.
        reduction: reduction of the ``loss_*`` outputs of :meth:`forward` and :meth:`loss_critic`:
            ``"none"`` (batch shape), ``"mean"`` or ``"sum"``. Default ``"mean"``.
        fisher_product: ``"auto"`` (default) uses :class:`GaussNewtonFisher`'s closed-form products for a tanh-MLP
            Gaussian actor with a state-independent log-std (``make_actor(..., activation="tanh",
            state_dependent_scale=False)``) and double back-propagation (:func:`fisher_vector_product`) for any
            other actor; ``"double_backprop"`` always uses the latter. ``fisher_reason`` says why the closed form
            is off when it is.

    Keys read (rename with :meth:`set_keys`): the actor's and the critic's ``in_keys`` (e.g. ``observation``),
    ``action``, ``sample_log_prob`` (default ``"action_log_prob"``), ``advantage`` and ``value_target`` (from
    :class:`~torchrl.objectives.value.GAE`). :meth:`forward` writes nothing into its input (it works on a shallow
    copy); the critic's output key is ``value`` (default ``"state_value"``).

    Outputs of :meth:`forward`: ``loss_objective`` (negated importance-weighted surrogate, differentiable in
    the actor), ``loss_critic`` (differentiable in the critic only), ``loss_entropy``, and detached diagnostics
    ``entropy``, ``kl_approx`` (sample estimate of :math:`D_{KL}(\\pi_{old}\\|\\pi_\\theta)` from log-probs) and
    ``explained_variance``.

    Note:
        Entropy and KL are analytic. For the tanh-Gaussian actor of :func:`torchrl_irl.networks.make_actor`, the
        KL between two ``TanhNormal``\\ s with the same tanh is exactly the KL of their base Gaussians (see
        :func:`~torchrl_irl.modules.analytic_kl`); the entropy reported (and used by ``entropy_coeff``) is that of the base Gaussian
        (see :func:`~torchrl_irl.modules.analytic_entropy`). Log-probabilities in the surrogate are those of the squashed
        distribution; the tanh Jacobian cancels in the ratio.

    Examples:
        >>> import torch
        >>> from torchrl.envs import ExplorationType, set_exploration_type
        >>> from torchrl.objectives.value import GAE
        >>> from torchrl_irl.envs import make_env
        >>> from torchrl_irl.networks import make_actor, make_value
        >>> torch.manual_seed(0)  # doctest: +ELLIPSIS
        <torch._C.Generator object at ...>
        >>> env = make_env("Pendulum-v1", seed=0)
        >>> actor = make_actor(env.action_spec, 3, hidden_sizes=(32,), activation="tanh",
        ...                    state_dependent_scale=False)
        >>> critic = make_value(3, hidden_sizes=(32,))
        >>> with torch.no_grad(), set_exploration_type(ExplorationType.RANDOM):  # sampled actions
        ...     batch = env.rollout(200, actor)
        ...     _ = GAE(gamma=0.99, lmbda=0.97, value_network=critic, average_gae=False)(batch)
        >>> loss = TRPOLoss(actor, critic, max_kl=0.01)
        >>> sorted(loss(batch).keys())
        ['entropy', 'explained_variance', 'kl_approx', 'loss_critic', 'loss_entropy', 'loss_objective']
        >>> info = loss.policy_step(batch)
        >>> bool(info["step_accepted"]), bool(info["kl"] <= 0.01)
        (True, True)
    """

    @dataclass
    class _AcceptedKeys:
        """Tensordict keys the loss reads, renamed with ``set_keys(name=key)``.

        Attributes:
            advantage: advantage estimate (from GAE). Defaults to ``"advantage"``.
            value_target: regression target of the value function. Defaults to ``"value_target"``.
            value: the critic's output key. Defaults to ``"state_value"``.
            sample_log_prob: log-probability of ``action`` under the behaviour policy, recorded at collection.
                Defaults to ``"action_log_prob"``.
            action: the action taken. Defaults to ``"action"``.
        """

        advantage: NestedKey = "advantage"
        value_target: NestedKey = "value_target"
        value: NestedKey = "state_value"
        sample_log_prob: NestedKey = "action_log_prob"
        action: NestedKey = "action"

    default_keys = _AcceptedKeys
    tensor_keys: _AcceptedKeys

    actor_network: ProbabilisticTensorDictSequential
    critic_network: TensorDictModule
    actor_network_params: TensorDictParams
    critic_network_params: TensorDictParams
    target_actor_network_params: TensorDictParams
    target_critic_network_params: TensorDictParams

    def __init__(
        self,
        actor_network: ProbabilisticTensorDictSequential,
        critic_network: TensorDictModule,
        *,
        max_kl: float = 0.01,
        damping: float = 0.1,
        cg_iters: int = 10,
        cg_residual_tol: float = 1e-10,
        backtrack_iters: int = 10,
        backtrack_coeff: float = 0.8,
        entropy_coeff: float = 0.0,
        normalize_advantage: bool = True,
        loss_critic_type: Literal["l2", "l1", "smooth_l1"] = "l2",
        reduction: Literal["none", "mean", "sum"] = "mean",
        fisher_product: Literal["auto", "double_backprop"] = "auto",
    ) -> None:
        _check("max_kl", max_kl, max_kl > 0, "a positive float, e.g. 0.01")
        _check("damping", damping, damping >= 0, "a float >= 0, e.g. 0.1")
        _check("cg_iters", cg_iters, int(cg_iters) == cg_iters and cg_iters >= 1, "an int >= 1, e.g. 10")
        _check("cg_residual_tol", cg_residual_tol, cg_residual_tol >= 0, "a float >= 0, e.g. 1e-10")
        _check(
            "backtrack_iters",
            backtrack_iters,
            int(backtrack_iters) == backtrack_iters and backtrack_iters >= 1,
            "an int >= 1, e.g. 10",
        )
        _check("backtrack_coeff", backtrack_coeff, 0 < backtrack_coeff < 1, "a float in (0, 1), e.g. 0.8")
        _check("entropy_coeff", entropy_coeff, entropy_coeff >= 0, "a float >= 0")
        _check("reduction", reduction, reduction in ("none", "mean", "sum"), "'none', 'mean' or 'sum'")
        _check(
            "fisher_product",
            fisher_product,
            fisher_product in ("auto", "double_backprop"),
            "'auto' or 'double_backprop'",
        )
        _check(
            "loss_critic_type",
            loss_critic_type,
            loss_critic_type in ("l2", "l1", "smooth_l1"),
            "'l2', 'l1' or 'smooth_l1'",
        )
        if not hasattr(actor_network, "get_dist"):
            raise TypeError(
                f"actor_network: expected a probabilistic TorchRL actor with get_dist() (ProbabilisticActor), got "
                f"{type(actor_network).__name__}."
            )
        actor_ids = {id(p) for p in actor_network.parameters()}
        shared = [n for n, p in critic_network.named_parameters() if id(p) in actor_ids]
        if shared:
            raise ValueError(
                f"critic_network shares parameters with actor_network ({shared[:3]}...): TRPO steps the actor with "
                "a natural gradient while the critic is fitted by its own optimiser. Use separate networks."
            )
        super().__init__()
        self._in_keys = None
        self.convert_to_functional(actor_network, "actor_network")
        self.convert_to_functional(critic_network, "critic_network")
        self.max_kl = float(max_kl)
        self.damping = float(damping)
        self.cg_iters = int(cg_iters)
        self.cg_residual_tol = float(cg_residual_tol)
        self.backtrack_iters = int(backtrack_iters)
        self.backtrack_coeff = float(backtrack_coeff)
        self.entropy_coeff = float(entropy_coeff)
        self.normalize_advantage = bool(normalize_advantage)
        self.loss_critic_type = loss_critic_type
        self.reduction = reduction
        self.fisher_product = fisher_product
        self._gauss_newton: GaussNewtonFisher | None = None
        if fisher_product == "auto":
            try:
                actor = TensorActor(actor_network)
            except TypeError as err:
                self.fisher_reason = str(err)
            else:
                self.fisher_reason = GaussNewtonFisher.unsupported(actor, self.policy_parameters())
                if self.fisher_reason is None:
                    self._gauss_newton = GaussNewtonFisher(actor, self.policy_parameters())
        else:
            self.fisher_reason = "fisher_product='double_backprop'"

    # -- keys -----------------------------------------------------------------------------------------------------

    def _forward_value_estimator_keys(self, **kwargs) -> None:
        # No value estimator lives inside the loss (GAE runs before it); only the in_keys need refreshing.
        self._in_keys = None

    @property
    def in_keys(self) -> list[NestedKey]:
        if self._in_keys is None:
            keys = [*self.actor_network.in_keys, *self.critic_network.in_keys]
            keys += [
                self.tensor_keys.action,
                self.tensor_keys.sample_log_prob,
                self.tensor_keys.advantage,
                self.tensor_keys.value_target,
            ]
            self._in_keys = list(dict.fromkeys(keys))
        return self._in_keys

    @property
    def out_keys(self) -> list[str]:
        return ["loss_objective", "loss_critic", "loss_entropy", "entropy", "kl_approx", "explained_variance"]

    # -- pieces ---------------------------------------------------------------------------------------------------

    def policy_parameters(self) -> list[torch.nn.Parameter]:
        """The actor parameters :meth:`policy_step` updates (those that require grad), in a fixed order."""
        return [p for p in self.actor_network_params.values(include_nested=True, leaves_only=True) if p.requires_grad]

    def get_dist(self, tensordict: TensorDictBase) -> D.Distribution:
        """The actor's distribution on ``tensordict`` with the current parameters (writes its params into it)."""
        with self.actor_network_params.to_module(self.actor_network, preserve_module_state=False):
            return self.actor_network.get_dist(tensordict)

    def _get(self, tensordict: TensorDictBase, name: str) -> torch.Tensor:
        key = getattr(self.tensor_keys, name)
        value = tensordict.get(key, None)
        if value is None:
            hint = {
                "advantage": "run a value estimator first, e.g. torchrl.objectives.value.GAE(...)(tensordict)",
                "value_target": "run a value estimator first, e.g. torchrl.objectives.value.GAE(...)(tensordict)",
                "sample_log_prob": "collect with a ProbabilisticActor(return_log_prob=True)",
            }.get(name, f"or rename it with loss.set_keys({name}=...)")
            raise KeyError(f"TRPOLoss: key {key!r} ({name}) not found in the input tensordict; {hint}.")
        return value

    def _advantage(self, tensordict: TensorDictBase, like: torch.Tensor) -> torch.Tensor:
        advantage = self._get(tensordict, "advantage").detach()
        if advantage.shape != like.shape:
            if advantage.shape[:-1] == like.shape and advantage.shape[-1] == 1:
                advantage = advantage.squeeze(-1)
            else:
                raise ValueError(
                    f"TRPOLoss: {self.tensor_keys.advantage!r} has shape {tuple(advantage.shape)}, expected "
                    f"{tuple(like.shape)} or {(*like.shape, 1)} (the log-prob's shape)."
                )
        if self.normalize_advantage and advantage.numel() > 1:
            # population std and a floor: a constant batch gives zeros, never a division by zero
            advantage = (advantage - advantage.mean()) / advantage.std(correction=0).clamp_min(1e-8)
        return advantage

    def _old_log_prob(self, tensordict: TensorDictBase) -> torch.Tensor:
        old_log_prob = self._get(tensordict, "sample_log_prob")
        if old_log_prob.requires_grad:
            raise RuntimeError(
                f"TRPOLoss: the stored {self.tensor_keys.sample_log_prob!r} requires grad; collect it under "
                "torch.no_grad() (TorchRL collectors do)."
            )
        return old_log_prob

    def _log_prob(self, dist: D.Distribution, tensordict: TensorDictBase) -> torch.Tensor:
        action = self._get(tensordict, "action")
        if action.requires_grad:
            raise RuntimeError(f"TRPOLoss: the stored {self.tensor_keys.action!r} requires grad.")
        return dist.log_prob(action)

    def loss_critic(self, tensordict: TensorDictBase) -> torch.Tensor:
        """Value regression loss :math:`\\ell(V_\\phi(s), \\text{value\\_target})`, reduced by ``reduction``.

        Only the critic's parameters receive gradients. The input is not modified.
        """
        td = tensordict.clone(False)
        loss, _, _ = self._critic_loss(td)
        return self._reduce_loss(loss, td)

    def _critic_loss(self, td: TensorDictBase) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        target = self._get(td, "value_target").detach()
        with self.critic_network_params.to_module(self.critic_network, preserve_module_state=False):
            value = self.critic_network(td).get(self.tensor_keys.value)
        loss = distance_loss(target, value, loss_function=self.loss_critic_type)
        if loss.ndim > td.ndim and loss.shape[-1] == 1:
            loss = loss.squeeze(-1)
        return loss, value, target

    def forward(self, tensordict: TensorDictBase) -> TensorDictBase:
        """Surrogate, critic and entropy losses plus diagnostics on one batch (see the class docstring).

        ``loss_objective`` is differentiable in the actor (its gradient is the policy gradient TRPO
        preconditions); the TRPO update itself is :meth:`policy_step`.
        """
        td = tensordict.clone(False)
        old_log_prob = self._old_log_prob(td)
        dist = self.get_dist(td)
        log_prob = self._log_prob(dist, td)
        advantage = self._advantage(td, log_prob)
        ratio = (log_prob - old_log_prob).exp()
        entropy = analytic_entropy(dist)
        loss_critic, value, target = self._critic_loss(td)
        with torch.no_grad():
            explained_variance = 1 - (target - value).var(correction=0) / target.var(correction=0).clamp_min(1e-8)
        return TensorDict(
            {
                "loss_objective": self._reduce_loss(-(ratio * advantage), td),
                "loss_critic": self._reduce_loss(loss_critic, td),
                "loss_entropy": self._reduce_loss(-self.entropy_coeff * entropy, td),
                "entropy": entropy.detach().mean(),
                "kl_approx": (old_log_prob - log_prob).detach().mean(),
                "explained_variance": explained_variance,
            },
            batch_size=[],
        )

    def _objective(
        self,
        tensordict: TensorDictBase,
        advantage: torch.Tensor,
        old_log_prob: torch.Tensor,
        old_dist: D.Distribution | None,
    ) -> tuple[torch.Tensor, torch.Tensor | None, torch.Tensor]:
        """Surrogate (+ entropy bonus), mean KL to ``old_dist`` (if given) and mean entropy, at the current params."""
        dist = self.get_dist(tensordict)
        log_prob = self._log_prob(dist, tensordict)
        entropy = analytic_entropy(dist).mean()
        objective = ((log_prob - old_log_prob).exp() * advantage).mean()
        if self.entropy_coeff:
            objective = objective + self.entropy_coeff * entropy
        kl = None if old_dist is None else analytic_kl(old_dist, dist).mean()
        return objective, kl, entropy

    @staticmethod
    @torch.no_grad()
    def _assign(params: list[torch.nn.Parameter], start: list[torch.Tensor], step: torch.Tensor | None, frac: float):
        offset = 0
        for p, p0 in zip(params, start, strict=True):
            if step is None:
                p.copy_(p0)
            else:
                n = p0.numel()
                p.copy_(p0 + frac * step[offset : offset + n].view_as(p0))
                offset += n

    @torch.enable_grad()  # the step differentiates even when the caller's loop runs under torch.no_grad()
    def policy_step(self, tensordict: TensorDictBase) -> TensorDict:
        """One TRPO update of the actor's parameters, in place; returns detached diagnostics.

        Steps: advantages (standardised); frozen copy of :math:`\\pi_{old}`; :math:`g = \\nabla L`; CG on the damped
        Fisher-vector product; full step :math:`\\sqrt{2\\delta / s^\\top F s}\\,s`; backtracking over fractions
        ``backtrack_coeff**i`` accepting the first with surrogate improvement ``> 0`` and mean KL ``<= max_kl``.
        If no fraction is accepted, or the gradient / curvature is not finite, the parameters are restored
        bitwise and ``step_fraction`` is 0. Entries with a ``("collector", "mask")`` / ``"shifted_valid"``
        mask (padded trajectories) are dropped first. The input is not modified and no ``.grad`` is written.

        Returns:
            TensorDict of scalars: ``kl`` (mean KL of the accepted step, 0 if none), ``expected_improvement``
            (:math:`g^\\top \\Delta\\theta` for the accepted step, for the full step if none was accepted),
            ``actual_improvement`` (surrogate gain, 0 if none), ``step_fraction``, ``step_accepted``,
            ``line_search_iterations`` (trials evaluated), ``cg_iterations``, ``cg_residual`` (:math:`\\|r\\|` of CG),
            ``grad_norm``, ``full_step_norm``, ``entropy`` (after the update) and ``surrogate`` (before it).
        """
        td = self._select_valid(tensordict.clone(False))
        params = self.policy_parameters()
        old_log_prob = self._old_log_prob(td)
        theta_old = [p.detach().clone() for p in params]
        advantage = self._advantage(td, old_log_prob)
        with torch.no_grad():
            old_dist = self.get_dist(td)  # frozen: its parameters carry no graph

        objective, _, entropy = self._objective(td, advantage, old_log_prob, None)
        grad = flat_grad(objective, params)
        objective, entropy = objective.detach(), entropy.detach()
        diag = {
            "kl": 0.0,
            "expected_improvement": 0.0,
            "actual_improvement": 0.0,
            "step_fraction": 0.0,
            "step_accepted": False,
            "line_search_iterations": 0,
            "cg_iterations": 0,
            "cg_residual": float("nan"),
            "grad_norm": float(grad.norm()),
            "full_step_norm": 0.0,
            "entropy": float(entropy),
            "surrogate": float(objective),
        }
        if not torch.isfinite(grad).all() or not torch.isfinite(objective):
            logger.warning("TRPO: non-finite surrogate or gradient; skipping the policy step (parameters unchanged).")
            return self._diagnostics(diag)
        if float(grad.norm()) == 0.0:
            logger.debug("TRPO: zero policy gradient; nothing to do.")
            return self._diagnostics(diag)

        cg, shs = self._natural_gradient(td, old_dist, params, grad)
        step_dir = cg.solution
        diag["cg_iterations"] = cg.iterations
        diag["cg_residual"] = float(cg.residual_norm_sq.sqrt())
        if not torch.isfinite(shs) or shs <= 0 or not torch.isfinite(step_dir).all():
            logger.warning("TRPO: non-positive or non-finite curvature s^T F s = %.3g; skipping the step.", float(shs))
            return self._diagnostics(diag)
        full_step = step_dir * torch.sqrt(2 * self.max_kl / shs)
        expected_full = float(grad.dot(full_step))
        diag["full_step_norm"] = float(full_step.norm())
        diag["expected_improvement"] = expected_full

        accepted = False
        for i in range(self.backtrack_iters):
            frac = self.backtrack_coeff**i
            self._assign(params, theta_old, full_step, frac)
            with torch.no_grad():
                new_objective, kl, new_entropy = self._objective(td, advantage, old_log_prob, old_dist)
            improvement = float(new_objective - objective)
            diag["line_search_iterations"] = i + 1
            if math.isfinite(improvement) and torch.isfinite(kl) and kl <= self.max_kl and improvement > 0:
                accepted = True
                diag.update(
                    kl=float(kl),
                    actual_improvement=improvement,
                    expected_improvement=frac * expected_full,
                    step_fraction=frac,
                    step_accepted=True,
                    entropy=float(new_entropy),
                )
                break
        if not accepted:
            self._assign(params, theta_old, None, 0.0)
            logger.info(
                "TRPO: line search found no improving step within KL %.3g in %d trials; parameters restored.",
                self.max_kl,
                self.backtrack_iters,
            )
        return self._diagnostics(diag)

    def _natural_gradient(
        self,
        td: TensorDictBase,
        old_dist: D.Distribution,
        params: list[torch.nn.Parameter],
        grad: torch.Tensor,
    ) -> tuple[ConjugateGradientResult, torch.Tensor]:
        """CG solution of ``(F + damping I) s = grad`` and ``s^T (F + damping I) s`` (the graph dies on return)."""
        if self._gauss_newton is not None:  # closed form (GaussNewtonFisher), the same F at θ_old
            fvp = self._gauss_newton.products(td, self.damping)
        else:
            kl_grad = flat_grad(analytic_kl(old_dist, self.get_dist(td)).mean(), params, create_graph=True)

            def fvp(v: torch.Tensor) -> torch.Tensor:
                return fisher_vector_product(kl_grad, params, v, damping=self.damping)

        cg = conjugate_gradient(fvp, grad, max_iters=self.cg_iters, residual_tol=self.cg_residual_tol)
        return cg, cg.solution.dot(fvp(cg.solution)).detach()

    def _select_valid(self, td: TensorDictBase) -> TensorDictBase:
        for key in self._loss_mask_keys():
            mask = td.get(key, None)
            if mask is None:
                continue
            while mask.ndim > td.ndim and mask.shape[-1] == 1:
                mask = mask.squeeze(-1)
            td = td[mask]
        return td

    @staticmethod
    def _diagnostics(diag: dict) -> TensorDict:
        out = {}
        for name, value in diag.items():
            dtype = torch.bool if isinstance(value, bool) else torch.int64 if isinstance(value, int) else torch.float32
            out[name] = torch.tensor(value, dtype=dtype)
        return TensorDict(out, batch_size=[])


def _check(name: str, value, ok: bool, expected: str) -> None:
    if not ok:
        raise ValueError(f"TRPOLoss: {name} must be {expected}, got {value!r}.")
