"""Hand-derived gradients for the small tanh MLPs of the on-policy updates (the PPO minibatch step, the value fit).

At the throughput benchmark's sizes (64×64 tanh networks, minibatches of 64) a PPO minibatch step on autograd is
about 1 ms on a laptop CPU, almost all of it per-op overhead: recording the graph, the engine's bookkeeping, and
about 40 tiny kernels forward and 60 backward. A ``Linear``/``Tanh`` stack has a backward pass short enough to
write out: :class:`~torchrl_irl.modules.TanhMLP` (in :mod:`torchrl_irl.modules`, beside the other plain-tensor views
of TorchRL modules) runs a TorchRL :class:`~torchrl.modules.MLP` forward on plain tensors without autograd and
back-propagates a given output gradient into gradient buffers, one ``linear``/``mm``/``sum``/``tanh_backward`` per
layer. The optimiser is still the caller's ``torch.optim`` optimiser, stepped on ``.grad`` fields that are
views of one flat buffer (so clipping the norm is one reduction and one multiply).

* :class:`~torchrl_irl.modules.TanhMLP` (re-exported) -- forward with cached activations, and the backward of
  any output gradient;
* :class:`FlatGrads` -- one contiguous buffer whose slices are the parameters' ``.grad``;
* :func:`l2_value_grad` -- the mean squared value error and its gradient w.r.t. the value;
* :class:`WrittenOutPPO` -- ClipPPOLoss's clipped objective + value loss and their gradient for a
  ``make_actor(..., activation="tanh", state_dependent_scale=False)`` actor and a ``make_value`` critic, and
  :func:`normalized_advantages`, its per-minibatch advantage standardisation for a whole epoch at once;
* :class:`FusedAdamStep` -- ``step()`` of a ``torch.optim.Adam(fused=True)`` straight to its kernel (without
  the optimiser's per-call Python: hooks, grouping, profiler records), bitwise the same update (tested).

``tests/trainers/test_backprop.py`` checks every gradient against autograd; the PPO and value-fit paths built on
them are checked against TorchRL's ``ClipPPOLoss`` and the TensorDict value fit in
``tests/trainers/test_adversarial.py``.
"""

from __future__ import annotations

import math

import torch

from torchrl_irl.modules import TanhMLP, TensorActor

__all__ = ["FlatGrads", "FusedAdamStep", "TanhMLP", "WrittenOutPPO", "l2_value_grad", "normalized_advantages"]


class FlatGrads:
    """One contiguous gradient buffer whose slices are installed as the parameters' ``.grad`` fields.

    A ``torch.optim`` optimiser over the same parameters then steps on it unchanged; the gradient norm is one
    reduction over :attr:`flat`. The ``.grad`` views stay installed as long as nothing sets them to ``None``
    (``zero_grad(set_to_none=True)``); :meth:`install` puts them back.
    """

    def __init__(self, params: list[torch.Tensor]) -> None:
        self.params = list(params)
        first = self.params[0]
        self.flat = torch.zeros(sum(p.numel() for p in self.params), dtype=first.dtype, device=first.device)
        self.views: list[torch.Tensor] = []
        offset = 0
        for p in self.params:
            self.views.append(self.flat[offset : offset + p.numel()].view_as(p))
            offset += p.numel()
        self.install()

    def install(self) -> None:
        for p, view in zip(self.params, self.views, strict=True):
            if p.grad is not view:
                p.grad = view

    def of(self, params: list[torch.Tensor]) -> list[torch.Tensor]:
        """The gradient views of ``params`` (a subset of :attr:`params`, in the order given)."""
        index = {id(p): i for i, p in enumerate(self.params)}
        return [self.views[index[id(p)]] for p in params]

    def clip_norm_(self, max_norm: float) -> torch.Tensor:
        """``torch.nn.utils.clip_grad_norm_(params, max_norm)`` on the flat buffer; returns the norm before."""
        norm = torch.linalg.vector_norm(self.flat, 2.0)
        self.flat.mul_((max_norm / (norm + 1e-6)).clamp(max=1.0))
        return norm


def l2_value_grad(
    value: torch.Tensor, target: torch.Tensor, coeff: torch.Tensor | float = 1.0
) -> tuple[torch.Tensor, torch.Tensor]:
    """``(coeff · mean((target − value)²), ∂/∂value)``: TorchRL's ``distance_loss(target, value, "l2")`` (an
    element-wise ``mse_loss``) scaled and averaged, with its gradient."""
    diff = value - target
    loss = (coeff * diff.square()).mean()
    grad = diff * (coeff * 2.0 / diff.numel())
    return loss, grad


def normalized_advantages(advantage: torch.Tensor, minibatch_size: int) -> torch.Tensor:
    """ClipPPOLoss's per-minibatch standardisation (unbiased std, clamped at float32 resolution) of consecutive
    minibatches of ``minibatch_size`` rows, all at once: full minibatches as one ``[k, minibatch, ...]`` view."""
    eps = torch.finfo(torch.float).resolution
    out = torch.empty_like(advantage)
    size, n = minibatch_size, advantage.shape[0]
    full = n // size * size
    if full:
        blocks = advantage[:full].reshape(n // size, size, *advantage.shape[1:])
        dims = tuple(range(1, blocks.ndim))
        mean, std = blocks.mean(dims, keepdim=True), blocks.std(dims, keepdim=True).clamp_min(eps)
        out[:full] = ((blocks - mean) / std).reshape(full, *advantage.shape[1:])
    if full < n:
        rest = advantage[full:]
        out[full:] = (rest - rest.mean()) / rest.std().clamp_min(eps) if rest.numel() > 1 else rest
    return out


class WrittenOutPPO:
    """ClipPPOLoss's objective and its gradient by hand, for a tanh-MLP TanhNormal actor and a tanh-MLP critic.

    The objective of ``PPOUpdate``'s tensor fast path (``ClipPPOLoss.forward`` for ``entropy_bonus=False``, no value
    clipping, ``reduction="mean"``, an ``"l2"`` critic loss): :meth:`minibatch` returns the loss and its four
    diagnostics and writes ``∂loss/∂θ`` of every parameter into :attr:`grads` (their ``.grad`` fields).

    Args:
        actor: the :class:`~torchrl_irl.modules.TensorActor` of a ``make_actor(..., activation="tanh",
            state_dependent_scale=False)`` actor.
        critic_net: the critic's tanh MLP (``make_value``'s ``module``).
        params: the trained parameters (exactly the actor MLP's, its log-std and the critic MLP's).

    Raises:
        TypeError: for other networks (:meth:`unsupported` says why).
    """

    def __init__(self, actor: TensorActor, critic_net: torch.nn.Module, params: list[torch.Tensor]) -> None:
        reason = self.unsupported(actor, critic_net, params)
        if reason is not None:
            raise TypeError(f"WrittenOutPPO: {reason}.")
        self.actor_mlp, self.critic_mlp = TanhMLP(actor.net[0]), TanhMLP(critic_net)
        self.log_std = actor.net[1].state_independent_scale
        self.scale_lb = float(actor.net[1].scale_lb)
        self.grads = FlatGrads(params)
        self.grad_actor = self.grads.of(self.actor_mlp.parameters())
        self.grad_critic = self.grads.of(self.critic_mlp.parameters())
        (self.grad_log_std,) = self.grads.of([self.log_std])

    @staticmethod
    def prepare(data: dict[str, torch.Tensor]) -> dict[str, torch.Tensor]:
        """Adds ``lw_offset``, the per-row constants of ``log π(a|s) − log π_old(a|s)``, to the fast path's batch
        (``PPOUpdate._fast_data``: ``lp_u``, ``lp_jacobian``, ``log_prob``, ...), once per batch."""
        action_dim = data["lp_u"].shape[-1]
        offset = -(data["lp_jacobian"] + data["log_prob"]) - action_dim * math.log(math.sqrt(2 * math.pi))
        return {**data, "lw_offset": offset}

    @staticmethod
    def unsupported(actor: TensorActor, critic_net: torch.nn.Module, params: list[torch.Tensor]) -> str | None:
        """Why the networks are not covered (``None`` if they are)."""
        net = actor.net
        reason = actor.gaussian_head_unsupported()
        if reason is not None:
            return reason
        head = net[1]
        if not isinstance(head.state_independent_scale, torch.nn.Parameter) or head._forward_hooks:
            return "the actor's log-std is not a plain parameter"
        for what, mlp in (("actor", net[0]), ("critic", critic_net)):
            reason = TanhMLP.unsupported(mlp)
            if reason is not None:
                return f"{what}: {reason}"
        owned = [*TanhMLP(net[0]).parameters(), head.state_independent_scale, *TanhMLP(critic_net).parameters()]
        if len({id(p) for p in owned}) != len(owned) or {id(p) for p in owned} != {id(p) for p in params}:
            return "the trained parameters are not exactly the actor MLP, its log-std and the critic MLP"
        if len({(p.dtype, p.device) for p in owned}) != 1:
            return "parameters of several dtypes or devices"
        return None

    def minibatch(
        self, mb: dict[str, torch.Tensor], clip_low: torch.Tensor, clip_high: torch.Tensor, critic_coeff: torch.Tensor
    ) -> tuple[torch.Tensor, torch.Tensor]:
        """``PPOUpdate._minibatch_loss_eager``'s objective and its gradient, written into the flat ``.grad`` buffer (call
        under ``torch.no_grad()``).

        Note:
            With ``u = atanh``-inverted actions, ``d = u − loc``, ``σ = max(exp θ, lb)`` and
            ``log π = Σ_j [−d_j²/(2σ_j²) − log σ_j] − const − C(a)``: ``∂ log π/∂loc = d/σ²`` and
            ``∂ log π/∂θ = (d²/σ² − 1)·[exp θ ≥ lb]``. For ``w = log π − log π_old`` the clipped objective
            ``−mean(min(e^w A, e^{clip(w)} A))`` has ``∂/∂w = −m e^w A / B`` with ``m = 1`` inside the clip range
            (both terms are equal there), and outside it ``m = 1`` where the unclipped term is the smaller, ``0``
            where it is the larger -- autograd's rules for ``minimum`` and ``clamp`` (zero gradient outside
            ``[low, high]``). Autograd splits a tie outside the range (``m = ½``); such a tie needs ``A = 0``,
            where the gradient is 0 either way, so ``m = [e^w A ≤ e^{clip(w)} A]`` covers every case.
        """
        advantage = mb["advantage"]  # standardised per minibatch (normalized_advantages)
        loc, actor_inputs = self.actor_mlp.forward(mb["actor_in"])
        raw_scale = self.log_std.exp()
        scale = raw_scale.clamp_min(self.scale_lb)
        inv_var = scale.square().reciprocal()
        diff = mb["lp_u"] - loc
        d_loc = diff * inv_var  # ∂ log π / ∂loc
        diff_sq_over_var = diff * d_loc
        # log π − log π_old = −½ Σ d²/σ² − Σ log σ + (per-row constants: −Σ log √(2π) − C(a) − log π_old)
        log_weight = (diff_sq_over_var.sum(-1) * -0.5 - scale.log().sum() + mb["lw_offset"]).unsqueeze(-1)
        gain1 = log_weight.exp() * advantage
        log_weight_clip = log_weight.clamp(clip_low, clip_high)
        gain2 = log_weight_clip.exp() * advantage
        loss_objective = -torch.minimum(gain1, gain2).mean()
        d_log_prob = (gain1 * (gain1 <= gain2)).mul_(-1.0 / gain1.shape[0])
        self.actor_mlp.backward(d_log_prob * d_loc, actor_inputs, self.grad_actor)
        d_log_prob = d_log_prob.squeeze(-1)
        d_log_std = d_log_prob @ diff_sq_over_var - d_log_prob.sum()
        torch.mul(d_log_std, raw_scale >= self.scale_lb, out=self.grad_log_std)
        value, critic_inputs = self.critic_mlp.forward(mb["critic_in"])
        loss_critic, d_value = l2_value_grad(value, mb["value_target"], critic_coeff)
        self.critic_mlp.backward(d_value, critic_inputs, self.grad_critic)
        clip_fraction = (log_weight_clip != log_weight).to(log_weight.dtype).mean()
        diag = torch.stack([loss_objective, loss_critic, (-log_weight).mean(), clip_fraction])
        return loss_objective + loss_critic, diag


# torch releases whose torch.optim.adam._fused_adam this reproduces (tests/trainers/test_backprop.py checks it bitwise
# against Adam.step()); on any other release FusedAdamStep.unsupported says so and the callers use optimizer.step().
FUSED_ADAM_TORCH = ("2.13.",)


class FusedAdamStep:
    """``optimizer.step()`` for a ``torch.optim.Adam(..., fused=True)``, calling the fused kernel directly.

    ``Adam.step`` spends ~90 µs per call on a CPU in Python around one ``torch._fused_adam_`` kernel (hooks,
    grouping tensors by device, profiler records) -- as much as a 64×64 network's forward pass. This calls the
    kernel as ``torch.optim.adam._fused_adam`` does, on the optimiser's own state tensors, so the update and the
    optimiser's ``state_dict`` are exactly those of ``optimizer.step()`` (``tests/trainers/test_backprop.py``
    checks it bitwise against ``step()``; an Adam it does not cover makes :meth:`unsupported` say why and the
    caller use ``step()``). Call :meth:`refresh` after anything may have replaced the state (``load_state_dict``).
    """

    def __init__(self, optimizer: torch.optim.Optimizer) -> None:
        reason = self.unsupported(optimizer)
        if reason is not None:
            raise TypeError(f"FusedAdamStep: {reason}.")
        self.optimizer = optimizer
        self._state: list[list[torch.Tensor]] | None = None
        self.refresh()

    @staticmethod
    def unsupported(optimizer: torch.optim.Optimizer) -> str | None:
        """Why ``optimizer`` cannot be stepped here (``None`` if it can)."""
        if not torch.__version__.startswith(FUSED_ADAM_TORCH):
            return f"torch {torch.__version__} is not among {FUSED_ADAM_TORCH} (run tests/trainers/test_backprop.py)"
        if type(optimizer) is not torch.optim.Adam:
            return f"{type(optimizer).__name__} is not torch.optim.Adam"
        if len(optimizer.param_groups) != 1:
            return "several parameter groups"
        group = optimizer.param_groups[0]
        expected = {"fused": True, "amsgrad": False, "maximize": False, "capturable": False, "differentiable": False}
        expected["decoupled_weight_decay"] = False
        for key, value in expected.items():
            if group.get(key) != value:
                return f"Adam {key}={group.get(key)!r} (needs {value!r})"
        if isinstance(group["lr"], torch.Tensor) or any(isinstance(b, torch.Tensor) for b in group["betas"]):
            return "a tensor lr or betas"
        if len({(p.device, p.dtype) for p in group["params"]}) != 1 or group["params"][0].is_complex():
            return "parameters of several devices/dtypes, or complex"
        if optimizer._optimizer_step_pre_hooks or optimizer._optimizer_step_post_hooks:
            return "step hooks are registered"
        return None

    def refresh(self) -> None:
        """Read the parameter group again and forget the cached state tensors (``load_state_dict`` replaces both)."""
        self.group = self.optimizer.param_groups[0]
        self.params: list[torch.Tensor] = list(self.group["params"])
        self._state = None

    def step(self) -> None:
        if self._state is None:
            states = [self.optimizer.state.get(p) for p in self.params]
            if any(not st for st in states):  # the first step initialises the state: let Adam do it
                self.optimizer.step()
                return
            self._state = [[st[name] for st in states] for name in ("exp_avg", "exp_avg_sq", "step")]
        exp_avgs, exp_avg_sqs, steps = self._state
        group = self.group
        beta1, beta2 = group["betas"]
        torch._foreach_add_(steps, 1)
        torch._fused_adam_(
            self.params,
            [p.grad for p in self.params],
            exp_avgs,
            exp_avg_sqs,
            [],
            steps,
            amsgrad=False,
            lr=group["lr"],
            beta1=beta1,
            beta2=beta2,
            weight_decay=group["weight_decay"],
            eps=group["eps"],
            maximize=False,
            grad_scale=None,
            found_inf=None,
        )
