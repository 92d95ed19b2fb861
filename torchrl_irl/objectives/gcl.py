r"""Guided Cost Learning's cost loss as a TorchRL :class:`~torchrl.objectives.LossModule`, in log space.

Finn, Levine & Abbeel (2016), "Guided Cost Learning: Deep Inverse Optimal Control via Policy Optimization",
arXiv:1603.00448. Sample-based MaxEnt inverse optimal control: the demonstrations are modelled as
``p_θ(τ) = exp(−c_θ(τ)) / Z`` and the negative log-likelihood is estimated with importance sampling::

    L_IOC(θ) = 1/N Σ_{τ_i ∈ D̂_demo} c_θ(τ_i) + log Ẑ,
    log Ẑ    = log 1/M Σ_{τ_j ∈ D̂_samp} exp(−c_θ(τ_j)) / q(τ_j)
             = logsumexp_j(−c_θ(τ_j) − log q(τ_j)) − log M,
    c_θ(τ)   = Σ_t c_θ(x_t, u_t),

plus the paper's regularisers along the demonstrations (weights ``lcr_weight``, ``mono_weight``)::

    g_lcr(τ)  = Σ_t [(c(x_{t+1}) − c(x_t)) − (c(x_t) − c(x_{t−1}))]²      (local constant rate)
    g_mono(τ) = Σ_t [max(0, c(x_t) − c(x_{t−1}) − 1)]²                     (monotonic progress)

The helpers (:func:`trajectory_cost`, :func:`log_partition_estimate`, :func:`importance_weights`,
:func:`effective_sample_size`, :func:`lcr_penalty`, :func:`mono_penalty`) work on plain tensors.

Note:
    **What q is.** ``log q(τ) = Σ_t log π(u_t|x_t)``, the action log-probabilities of the sampling policy. The
    dynamics factors ``p(x_1) Π p(x_{t+1}|x_t, u_t)`` are left out of ``q`` -- they are unknown, and common to
    every proposal -- so the partition function estimated is that of the dynamics-weighted MaxEnt model
    ``p_θ(τ) ∝ p(x_1) Π_t p(x_{t+1}|x_t, u_t) · exp(−c_θ(τ))``; for deterministic dynamics it is
    ``Z = Σ_{action sequences} exp(−c_θ(τ))`` (the test enumerates it on a tiny problem).

    **Demonstrations in the background batch** (Algorithm 2, line 4). With ``append_demos=True`` the demo batch
    is appended to the sample batch, so the background holds ``M + N`` trajectories and the loss is bounded
    below (the demo costs cannot run to −∞ alone). Every background trajectory then needs ``log q`` under the
    distribution the *appended* batch was drawn from: the mixture of the sampling policies and of a density of
    the demonstrations. The loss reads that value from ``log_q`` in both groups; computing it is the job of
    :class:`~torchrl_irl.trainers.gcl_samples.SampleBank` (the mixture over all past policies, and a rough demo
    density fitted by behavioural cloning -- the expert's own density is unknown).

    **Horizons.** All trajectories are compared over the same horizon ``H`` (the env's time limit): a time-limit
    truncation *is* the horizon (nothing is added), and a trajectory that terminates after ``L < H`` steps is
    completed with ``H − L`` absorbing steps (``absorbing`` flag, cost ``CostNetwork.absorbing_cost``, log
    probability 0 under every policy). Steps outside ``mask`` are ignored; see
    :mod:`torchrl_irl.data.trajectories`.
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass
from typing import Literal

import torch
from tensordict import TensorDict, TensorDictBase, TensorDictParams
from tensordict.nn import TensorDictModule, TensorDictModuleBase
from tensordict.utils import NestedKey
from torchrl.objectives import LossModule

from torchrl_irl.rewards.cost import COST_KEY
from torchrl_irl.torchrl_compat import reduce_loss

logger = logging.getLogger(__name__)

__all__ = [
    "GCLCostLoss",
    "effective_sample_size",
    "importance_weights",
    "lcr_penalty",
    "log_partition_estimate",
    "mono_penalty",
    "trajectory_cost",
]


# ----------------------------------------------------------------------------------------------------------------
# Plain-tensor helpers
# ----------------------------------------------------------------------------------------------------------------


def trajectory_cost(step_cost: torch.Tensor, mask: torch.Tensor | None = None) -> torch.Tensor:
    """``c(τ) = Σ_t c(x_t, u_t)`` over the valid steps: ``[N, H]`` (or ``[N, H, 1]``) → ``[N]``.

    Masked-out steps are excluded with ``torch.where`` (a non-finite cost there cannot leak in as ``0·inf``).
    """
    if step_cost.ndim == 3 and step_cost.shape[-1] == 1:
        step_cost = step_cost.squeeze(-1)
    if step_cost.ndim != 2:
        raise ValueError(f"step_cost: expected [N, H] or [N, H, 1] per-step costs, got shape {tuple(step_cost.shape)}.")
    if mask is None:
        return step_cost.sum(-1)
    return torch.where(mask.reshape(step_cost.shape).bool(), step_cost, torch.zeros_like(step_cost)).sum(-1)


def log_partition_estimate(trajectory_costs: torch.Tensor, log_q: torch.Tensor) -> torch.Tensor:
    r"""``log Ẑ = log 1/M Σ_j exp(−c(τ_j)) / q(τ_j) = logsumexp_j(−c_j − log q_j) − log M``.

    An unbiased estimate of ``Z = Σ_τ exp(−c(τ))`` (its log is biased low by Jensen, consistent as M grows) when
    the ``τ_j`` are drawn from ``q``; exact, for any sample, when ``q = exp(−c)/Z``.

    Examples:
        >>> c = torch.tensor([0.0, 1.0, 2.0])
        >>> log_z = torch.logsumexp(-c, 0)
        >>> torch.allclose(log_partition_estimate(c, -c - log_z), log_z)  # q = the optimal distribution
        True
    """
    log_w = -trajectory_costs - log_q.reshape(trajectory_costs.shape).to(trajectory_costs.dtype)
    return torch.logsumexp(log_w, 0) - math.log(log_w.shape[0])


def importance_weights(trajectory_costs: torch.Tensor, log_q: torch.Tensor) -> torch.Tensor:
    """Self-normalised importance weights ``w̃_j = w_j / Σ_k w_k``, ``w_j = exp(−c_j)/q_j``, via ``softmax``.

    Finite and summing to 1 for any finite input (computed in log space: no overflow).
    """
    log_w = -trajectory_costs - log_q.reshape(trajectory_costs.shape).to(trajectory_costs.dtype)
    return torch.softmax(log_w, 0)


def effective_sample_size(log_weights: torch.Tensor) -> torch.Tensor:
    """Kish's effective sample size ``(Σ w)² / Σ w²`` from log-weights: ``exp(2·lse(log w) − lse(2·log w))``.

    Between 1 (one sample carries all the weight) and M (uniform weights).
    """
    return torch.exp(2 * torch.logsumexp(log_weights, 0) - torch.logsumexp(2 * log_weights, 0))


def _pair_mask(mask: torch.Tensor | None, shape: torch.Size, lag: int) -> torch.Tensor:
    if mask is None:
        return torch.ones(shape[0], shape[1] - lag, dtype=torch.bool)  # moved beside the costs by the caller
    ok = mask.reshape(shape).bool()
    out = ok[:, lag:]
    for k in range(lag):
        out = out & ok[:, k : shape[1] - lag + k]
    return out


def lcr_penalty(step_cost: torch.Tensor, mask: torch.Tensor | None = None) -> torch.Tensor:
    r"""Local constant rate ``g_lcr(τ) = Σ_t [(c_{t+1} − c_t) − (c_t − c_{t−1})]²`` per trajectory, ``[N]``.

    Finn, Levine & Abbeel (2016), arXiv:1603.00448, Sec. 5: encourages the cost to change at a constant rate
    along a demonstration. Sums over the interior steps ``t`` whose neighbours ``t − 1`` and ``t + 1`` are all
    valid (``mask``); a trajectory with fewer than 3 valid steps has penalty 0.

    Examples:
        >>> lcr_penalty(torch.tensor([[0.0, 1.0, 2.0, 3.0]]))  # linear: no penalty
        tensor([0.])
        >>> lcr_penalty(torch.tensor([[0.0, 1.0, 0.0]]))  # (−1 − 1)² = 4
        tensor([4.])
    """
    if step_cost.ndim == 3 and step_cost.shape[-1] == 1:
        step_cost = step_cost.squeeze(-1)
    if step_cost.shape[-1] < 3:
        return step_cost.new_zeros(step_cost.shape[0])
    second = step_cost[:, 2:] - 2 * step_cost[:, 1:-1] + step_cost[:, :-2]
    valid = _pair_mask(mask, step_cost.shape, 2).to(second.device)
    return torch.where(valid, second.pow(2), torch.zeros_like(second)).sum(-1)


def mono_penalty(step_cost: torch.Tensor, mask: torch.Tensor | None = None, offset: float = 1.0) -> torch.Tensor:
    r"""Monotonic progress ``g_mono(τ) = Σ_t [max(0, c_t − c_{t−1} − offset)]²`` per trajectory, ``[N]``.

    Finn, Levine & Abbeel (2016), arXiv:1603.00448, Sec. 5, with ``offset = 1`` as written there: penalises a
    demonstration's cost rising by more than ``offset`` in one step (demos are taken to make progress). A
    negative ``offset`` demands a strict decrease of at least ``|offset|`` per step. Pairs ``(t − 1, t)`` count
    when both steps are valid.

    Examples:
        >>> mono_penalty(torch.tensor([[0.0, 3.0, 3.5, 0.0]]))  # only the +3 step exceeds 1: (3 − 1)² = 4
        tensor([4.])
    """
    if step_cost.ndim == 3 and step_cost.shape[-1] == 1:
        step_cost = step_cost.squeeze(-1)
    if step_cost.shape[-1] < 2:
        return step_cost.new_zeros(step_cost.shape[0])
    excess = torch.relu(step_cost[:, 1:] - step_cost[:, :-1] - offset)
    valid = _pair_mask(mask, step_cost.shape, 1).to(excess.device)
    return torch.where(valid, excess.pow(2), torch.zeros_like(excess)).sum(-1)


# ----------------------------------------------------------------------------------------------------------------
# The loss
# ----------------------------------------------------------------------------------------------------------------


class GCLCostLoss(LossModule):
    r"""Guided Cost Learning's IOC loss with the ``g_lcr`` / ``g_mono`` regularisers, on whole trajectories.

    Finn, Levine & Abbeel (2016), "Guided Cost Learning", arXiv:1603.00448 (Algorithm 2, Sec. 4-5)::

        loss_ioc  = 1/N Σ_i c_θ(τ_i) + log Ẑ,    log Ẑ = logsumexp_{j ∈ bg}(−c_θ(τ_j) − log q(τ_j)) − log |bg|
        loss_lcr  = lcr_weight  · 1/N Σ_i g_lcr(τ_i)
        loss_mono = mono_weight · 1/N Σ_i g_mono(τ_i)

    where ``i`` runs over the demo batch, ``bg`` is the background batch -- the sample batch, with the demo batch
    appended when ``append_demos`` (Algorithm 2, line 4) -- and ``c_θ(τ) = Σ_t c_θ(x_t, u_t)`` over the valid
    steps. Its gradient is ``1/N Σ_i ∇c_θ(τ_i) − Σ_{j ∈ bg} w̃_j ∇c_θ(τ_j)`` with the self-normalised weights
    ``w̃_j = softmax_j(−c_θ(τ_j) − log q(τ_j))``. Everything is computed in log space (``logsumexp``,
    ``softmax``): the loss and its gradient are finite for any finite costs and log-densities.

    See the module note for what ``q`` is, the mixture ``log q`` expected for the appended demos, and the
    treatment of horizons (time limits and terminations). The regularisers run over the demonstration's real
    steps: ``mask`` and not ``absorbing``.

    Args:
        cost_network: writes the per-step cost under ``cost`` (default ``"cost"``), e.g.
            :class:`~torchrl_irl.rewards.cost.CostNetwork`. Its parameters are the ones trained.

    Keyword Args:
        append_demos: append the demo batch to the background batch (default ``True``, as in the paper); the
            demos then need ``log_q`` too.
        lcr_weight: weight of ``g_lcr``; 0 (default) disables it.
        mono_weight: weight of ``g_mono``; 0 (default) disables it.
        mono_offset: the ``1`` of ``g_mono`` (see :func:`mono_penalty`). Default 1.0.
        reduction: ``"mean"`` (default), ``"sum"`` or ``"none"``. ``"none"`` returns every ``loss_*`` per
            demonstration, shape ``[N]`` (``loss_ioc_i = c_θ(τ_i) + log Ẑ``): the mean is the ``"mean"`` value.

    Keys read (rename with :meth:`set_keys`): groups ``demo`` and ``samples``, each a TensorDict of trajectories
    ``[num_trajectories, H]`` (the two ``H`` may differ) holding the cost network's ``in_keys``, ``mask``
    (``[n, H]``, valid steps; absent = all valid), ``absorbing`` (optional, ``[n, H]``) and ``log_q``
    (``log q(τ)``, one value per trajectory broadcast along ``H``, ``[n, H]``; required in ``demo`` only with
    ``append_demos``); ``cost`` from the
    network's output. Never the env reward. The input is not modified.

    Returns a TensorDict with ``loss_ioc`` (+ ``loss_lcr``, ``loss_mono`` when their weight is positive) and the
    detached diagnostics ``log_partition`` (``log Ẑ``), ``demo_cost`` and ``sample_cost`` (mean trajectory
    costs), ``demo_step_cost`` and ``sample_step_cost`` (mean cost per valid step), ``ess`` (effective sample
    size of the background weights), ``ess_fraction`` (``ess / |bg|``), ``max_weight``, ``demo_weight`` (the
    total self-normalised weight on the appended demos, 0 without), ``lcr`` and ``mono`` (mean unweighted
    penalties).

    Examples:
        >>> import torch
        >>> from tensordict import TensorDict
        >>> from torchrl_irl.rewards.cost import CostNetwork
        >>> cost = CostNetwork(3, 1, hidden_sizes=(16,))
        >>> loss = GCLCostLoss(cost, lcr_weight=0.1, mono_weight=0.1)
        >>> def trajectories(n, h=20):
        ...     return TensorDict({"observation": torch.randn(n, h, 3), "action": torch.randn(n, h, 1),
        ...                        "mask": torch.ones(n, h, dtype=torch.bool),
        ...                        "log_q": (-torch.rand(n, 1) * h).expand(n, h)}, [n, h])
        >>> out = loss(TensorDict(demo=trajectories(4), samples=trajectories(8)))
        >>> (out["loss_ioc"] + out["loss_lcr"] + out["loss_mono"]).backward()
        >>> bool(1 <= out["ess"] <= 12)
        True
    """

    @dataclass
    class _AcceptedKeys:
        """Keys read by the loss.

        Attributes:
            demo: the group holding the demonstration trajectories. Defaults to ``"demo"``.
            samples: the group holding the sampled (background) trajectories. Defaults to ``"samples"``.
            cost: the cost network's per-step output. Defaults to ``"cost"``.
            log_q: per-trajectory ``log q(τ)`` inside each group. Defaults to ``"log_q"``.
            mask: per-step validity inside each group. Defaults to ``"mask"``.
            absorbing: per-step absorbing-state flag inside each group (optional). Defaults to ``"absorbing"``.
        """

        demo: NestedKey = "demo"
        samples: NestedKey = "samples"
        cost: NestedKey = COST_KEY
        log_q: NestedKey = "log_q"
        mask: NestedKey = "mask"
        absorbing: NestedKey = "absorbing"

    default_keys = _AcceptedKeys
    tensor_keys: _AcceptedKeys
    cost_network: TensorDictModule
    cost_network_params: TensorDictParams
    target_cost_network_params: TensorDictParams

    def __init__(
        self,
        cost_network: TensorDictModuleBase,
        *,
        append_demos: bool = True,
        lcr_weight: float = 0.0,
        mono_weight: float = 0.0,
        mono_offset: float = 1.0,
        reduction: Literal["none", "mean", "sum"] = "mean",
    ) -> None:
        if not isinstance(cost_network, TensorDictModuleBase):
            raise TypeError(
                f"cost_network: expected a TensorDictModule writing 'cost', got {type(cost_network).__name__}. Use "
                "torchrl_irl.rewards.cost.CostNetwork, or wrap an nn.Module with TensorDictModule(net, in_keys=..., "
                "out_keys=['cost'])."
            )
        if reduction not in ("none", "mean", "sum"):
            raise ValueError(f"reduction: expected 'none', 'mean' or 'sum', got {reduction!r}.")
        for name, value in (("lcr_weight", lcr_weight), ("mono_weight", mono_weight)):
            if not (value >= 0 and math.isfinite(value)):
                raise ValueError(f"{name}: expected a finite weight >= 0 (0 disables the regulariser), got {value}.")
        super().__init__()
        self.append_demos = bool(append_demos)
        self.lcr_weight = float(lcr_weight)
        self.mono_weight = float(mono_weight)
        self.mono_offset = float(mono_offset)
        self.reduction = reduction
        self.convert_to_functional(cost_network, "cost_network")

    # ----------------------------------------------------------------- TorchRL plumbing
    def _forward_value_estimator_keys(self, **kwargs) -> None:  # no value estimator
        pass

    def _group_keys(self, with_log_q: bool) -> list[NestedKey]:
        keys = [*self.cost_network.in_keys, self.tensor_keys.mask]
        if with_log_q:
            keys.append(self.tensor_keys.log_q)
        return keys

    @property
    def in_keys(self) -> list[NestedKey]:
        out = []
        for group, with_q in ((self.tensor_keys.demo, self.append_demos), (self.tensor_keys.samples, True)):
            g = (group,) if isinstance(group, str) else tuple(group)
            for k in self._group_keys(with_q):
                out.append((*g, *((k,) if isinstance(k, str) else tuple(k))))
        return out

    @property
    def out_keys(self) -> list[str]:
        keys = ["loss_ioc"]
        if self.lcr_weight > 0:
            keys.append("loss_lcr")
        if self.mono_weight > 0:
            keys.append("loss_mono")
        return [
            *keys,
            "log_partition",
            "demo_cost",
            "sample_cost",
            "demo_step_cost",
            "sample_step_cost",
            "ess",
            "ess_fraction",
            "max_weight",
            "demo_weight",
            "lcr",
            "mono",
        ]

    # ----------------------------------------------------------------- data
    def _group(self, tensordict: TensorDictBase, which: Literal["demo", "samples"], with_log_q: bool):
        name = getattr(self.tensor_keys, which)
        data = tensordict.get(name, None)
        if not isinstance(data, TensorDictBase):
            raise KeyError(
                f"GCLCostLoss: expected the {which} trajectories as a sub-TensorDict under {name!r}, found "
                f"{type(data).__name__ if data is not None else 'nothing'} (top-level keys: {list(tensordict.keys())})."
                f" Call loss(TensorDict(demo=demo_trajectories, samples=sample_trajectories)) or rename the group "
                f"with loss.set_keys({which}=...)."
            )
        if data.batch_dims != 2 or data.shape[0] < 1:
            raise ValueError(
                f"GCLCostLoss: the {which} group must be trajectories with batch shape [num_trajectories >= 1, H], got "
                f"{tuple(data.batch_size)}. Pad episodes with torchrl_irl.data.trajectories.episodes_to_trajectories."
            )
        keys = self.cost_network.in_keys
        missing = [k for k in keys if k not in data.keys(True)]
        if with_log_q and self.tensor_keys.log_q not in data.keys(True):
            missing.append(self.tensor_keys.log_q)
        if missing:
            hint = (
                " With append_demos=True the demonstrations need log q(τ) under the background mixture "
                "(SampleBank.background_log_q), or pass append_demos=False."
                if which == "demo" and self.tensor_keys.log_q in missing
                else ""
            )
            raise KeyError(
                f"GCLCostLoss: the {which} trajectories (under {name!r}) lack {missing}; the loss reads the cost "
                f"network's in_keys {list(keys)}, {self.tensor_keys.mask!r} (optional) and {self.tensor_keys.log_q!r}."
                + hint
            )
        n, h = data.shape
        cost_in = data.select(*keys).detach()
        absorbing = data.get(self.tensor_keys.absorbing, None)
        if absorbing is not None:
            absorbing = absorbing.reshape(n, h).bool()
            # under the key the cost network reads (CostNetwork.absorbing_key), whatever this loss calls it
            cost_in.set(getattr(self.cost_network, "absorbing_key", self.tensor_keys.absorbing), absorbing)
        mask = data.get(self.tensor_keys.mask, None)
        mask = torch.ones(n, h, dtype=torch.bool, device=data.device) if mask is None else mask.reshape(n, h).bool()
        log_q = None
        if with_log_q:
            log_q = data.get(self.tensor_keys.log_q).detach()
            if not torch.isfinite(log_q).all():
                flat = log_q.reshape(-1)
                bad = ~torch.isfinite(flat)
                first = int(bad.nonzero()[0, 0])
                raise ValueError(
                    f"GCLCostLoss: {self.tensor_keys.log_q!r} of the {which} trajectories is not finite ({int(bad.sum())} "
                    f"entries, first at flat index {first}: {float(flat[first])}); log q(τ) must be finite (clamp actions "
                    "on tanh bounds before computing log-probabilities, as SampleBank does)."
                )
            if log_q.numel() == n * h and h > 1:
                log_q = log_q.reshape(n, h)
                if not (log_q == log_q[:, :1]).all():
                    raise ValueError(
                        f"GCLCostLoss: {self.tensor_keys.log_q!r} of the {which} trajectories varies along the time "
                        "dimension; it is one value per trajectory, log q(τ) = Σ_t log π(u_t|x_t), broadcast along "
                        "H. Sum per-step log-probabilities first (torchrl_irl.data.trajectories.trajectory_log_prob)."
                    )
                log_q = log_q[:, 0]
            log_q = log_q.reshape(n)
        return cost_in, mask, absorbing, log_q

    def _step_costs(self, cost_in: TensorDictBase) -> torch.Tensor:
        n, h = cost_in.shape
        with self.cost_network_params.to_module(self.cost_network):
            out = self.cost_network(cost_in.copy())
        cost = out.get(self.tensor_keys.cost, None)
        if cost is None:
            raise KeyError(
                f"GCLCostLoss: the loss reads the cost under {self.tensor_keys.cost!r}, but the cost network writes "
                f"{list(self.cost_network.out_keys)}. Build it with out_key={self.tensor_keys.cost!r} or call "
                "loss.set_keys(cost=<key>)."
            )
        if cost.numel() != n * h:
            raise ValueError(
                f"GCLCostLoss: expected one cost per step ({n}x{h}), got shape {tuple(cost.shape)}. The cost network "
                "must write a [*batch, 1] (or [*batch]) output."
            )
        return cost.reshape(n, h)

    # ----------------------------------------------------------------- loss
    def forward(self, tensordict: TensorDictBase) -> TensorDict:
        demo_in, demo_mask, demo_abs, demo_log_q = self._group(tensordict, "demo", self.append_demos)
        samp_in, samp_mask, _, samp_log_q = self._group(tensordict, "samples", True)
        demo_steps = self._step_costs(demo_in)
        samp_steps = self._step_costs(samp_in)
        demo_cost = trajectory_cost(demo_steps, demo_mask)
        samp_cost = trajectory_cost(samp_steps, samp_mask)
        m = samp_cost.shape[0]
        if self.append_demos:
            bg_cost = torch.cat([samp_cost, demo_cost])
            bg_log_q = torch.cat([samp_log_q, demo_log_q]).to(bg_cost.dtype)
        else:
            bg_cost, bg_log_q = samp_cost, samp_log_q.to(samp_cost.dtype)
        log_w = -bg_cost - bg_log_q
        log_z = torch.logsumexp(log_w, 0) - math.log(log_w.shape[0])
        per_demo = demo_cost + log_z
        out: dict[str, torch.Tensor] = {"loss_ioc": reduce_loss(per_demo, self.reduction)}

        reg_mask = demo_mask if demo_abs is None else demo_mask & ~demo_abs
        lcr = mono = None
        if self.lcr_weight > 0:
            lcr = lcr_penalty(demo_steps, reg_mask)
            out["loss_lcr"] = self.lcr_weight * reduce_loss(lcr, self.reduction)
        if self.mono_weight > 0:
            mono = mono_penalty(demo_steps, reg_mask, self.mono_offset)
            out["loss_mono"] = self.mono_weight * reduce_loss(mono, self.reduction)

        with torch.no_grad():
            log_w = log_w.detach()
            weights = torch.softmax(log_w, 0)
            demo_steps_d, samp_steps_d = demo_steps.detach(), samp_steps.detach()
            if lcr is None:
                lcr = lcr_penalty(demo_steps_d, reg_mask)
            if mono is None:
                mono = mono_penalty(demo_steps_d, reg_mask, self.mono_offset)
            ess = effective_sample_size(log_w)
            out.update(
                log_partition=log_z.detach(),
                demo_cost=demo_cost.detach().mean(),
                sample_cost=samp_cost.detach().mean(),
                demo_step_cost=_masked_mean(demo_steps_d, reg_mask),
                sample_step_cost=_masked_mean(samp_steps_d, samp_mask),
                ess=ess,
                ess_fraction=ess / log_w.shape[0],
                max_weight=weights.max(),
                demo_weight=weights[m:].sum() if self.append_demos else weights.new_zeros(()),
                lcr=lcr.detach().mean(),
                mono=mono.detach().mean(),
            )
        return TensorDict(out, batch_size=[])


def _masked_mean(x: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
    count = mask.sum()
    if count == 0:
        return x.new_zeros(())
    return torch.where(mask, x, torch.zeros_like(x)).sum() / count
