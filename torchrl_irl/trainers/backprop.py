"""Hand-derived gradients for the small tanh MLPs of the on-policy updates (the PPO minibatch step, the value fit).

At the throughput benchmark's sizes (64×64 tanh networks, minibatches of 64) a PPO minibatch step on autograd is
about 1 ms on a laptop CPU, almost all of it per-op overhead: recording the graph, the engine's bookkeeping, and
about 40 tiny kernels forward and 60 backward. A ``Linear``/``Tanh`` stack has a backward pass short enough to
write out: :class:`TanhMLP` runs a TorchRL :class:`~torchrl.modules.MLP` forward on plain tensors without autograd
and back-propagates a given output gradient into gradient buffers, one ``addmm``/``mm``/``sum``/``tanh_backward``
per layer. The optimiser is still the caller's ``torch.optim`` optimiser, stepped on ``.grad`` fields that are
views of one flat buffer (so clipping the norm is one reduction and one multiply).

* :class:`TanhMLP` -- forward with cached activations, and the backward of any output gradient;
* :class:`FlatGrads` -- one contiguous buffer whose slices are the parameters' ``.grad``;
* :func:`l2_value_grad` -- the mean squared value error and its gradient w.r.t. the value;
* :class:`FusedAdamStep` -- ``step()`` of a ``torch.optim.Adam(fused=True)`` straight to its kernel (without
  the optimiser's per-call Python: hooks, grouping, profiler records), bitwise the same update (tested).

``tests/trainers/test_backprop.py`` checks every gradient against autograd; the PPO and value-fit paths built on
them are checked against TorchRL's ``ClipPPOLoss`` and the TensorDict value fit in
``tests/trainers/test_adversarial.py``.
"""

from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import nn

__all__ = ["FlatGrads", "FusedAdamStep", "TanhMLP", "l2_value_grad"]

_tanh_backward = torch.ops.aten.tanh_backward


class TanhMLP:
    """A ``Linear`` → ``Tanh`` → … → ``Linear`` network on plain tensors, with its backward pass written out.

    The parameters are the module's own (shared, not copied): an optimiser stepping the module steps this too.

    Args:
        net: an ``nn.Sequential`` (e.g. TorchRL's ``MLP(..., activation_class=nn.Tanh)``) of ``nn.Linear`` layers
            with biases and one ``nn.Tanh`` between consecutive layers, no activation after the last.

    Raises:
        TypeError: for any other structure (see :meth:`unsupported`).
    """

    def __init__(self, net: nn.Module) -> None:
        reason = self.unsupported(net)
        if reason is not None:
            raise TypeError(f"TanhMLP: {reason}.")
        self.layers: list[nn.Linear] = [m for m in net if isinstance(m, nn.Linear)]

    @staticmethod
    def unsupported(net: nn.Module) -> str | None:
        """Why ``net`` is not a plain tanh MLP (``None`` if it is)."""
        if not isinstance(net, nn.Sequential):
            return f"expected an nn.Sequential of Linear/Tanh layers, got {type(net).__name__}"
        # TorchRL's MLP reshapes its output when out_features is a shape, and concatenates several inputs.
        if not isinstance(getattr(net, "out_features", 1), int):
            return "the MLP's out_features is a shape (its output is reshaped)"
        children = list(net)
        kinds = [type(m) for m in children]
        expected = [nn.Linear if i % 2 == 0 else nn.Tanh for i in range(len(children))]
        if not children or kinds != expected or len(children) % 2 == 0:
            return f"expected Linear, Tanh, Linear, ..., Linear, got {[k.__name__ for k in kinds]}"
        for m in [net, *children]:
            if m._forward_hooks or m._forward_pre_hooks or m._backward_hooks:
                return f"{type(m).__name__} has hooks"
        for m in children[::2]:
            if m.bias is None:
                return "a Linear layer without bias"
        return None

    def parameters(self) -> list[nn.Parameter]:
        """Weights and biases, first layer first (``[W1, b1, W2, b2, ...]``)."""
        return [t for layer in self.layers for t in (layer.weight, layer.bias)]

    def forward(self, x: torch.Tensor) -> tuple[torch.Tensor, list[torch.Tensor]]:
        """``(output, inputs of every layer)``. Call under ``torch.no_grad()`` (the hot paths enter it once per
        batch, not once per call): the parameters require grad, so autograd would otherwise record a graph."""
        inputs = []
        h = x
        last = len(self.layers) - 1
        for i, layer in enumerate(self.layers):
            inputs.append(h)
            h = F.linear(h, layer.weight, layer.bias)
            if i < last:
                h = torch.tanh(h)
        return h, inputs

    def backward(self, grad_out: torch.Tensor, inputs: list[torch.Tensor], grads: list[torch.Tensor]) -> None:
        """Write ``∂L/∂W``, ``∂L/∂b`` of every layer into ``grads`` (ordered as :meth:`parameters`) for the output
        gradient ``grad_out`` (``∂L/∂output``) of the :meth:`forward` call that returned ``inputs``. Call under
        ``torch.no_grad()``: ``out=`` into the ``.grad`` views of parameters is refused under autograd."""
        dz = grad_out
        for i in range(len(self.layers) - 1, -1, -1):
            h_in = inputs[i]
            torch.mm(dz.t(), h_in, out=grads[2 * i])
            torch.sum(dz, 0, out=grads[2 * i + 1])
            if i > 0:
                # h_in = tanh(z_{i-1}): dL/dz_{i-1} = (dz W_i) (1 - h_in²)
                dz = _tanh_backward(torch.mm(dz, self.layers[i].weight), h_in)


class FlatGrads:
    """One contiguous gradient buffer whose slices are installed as the parameters' ``.grad`` fields.

    A ``torch.optim`` optimiser over the same parameters then steps on it unchanged; the gradient norm is one
    reduction over :attr:`flat`. The ``.grad`` views stay installed as long as nothing sets them to ``None``
    (``zero_grad(set_to_none=True)``); :meth:`install` puts them back.
    """

    def __init__(self, params: list[torch.Tensor]) -> None:
        self.params = list(params)
        self.flat = torch.zeros(sum(p.numel() for p in self.params), dtype=self.params[0].dtype)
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
