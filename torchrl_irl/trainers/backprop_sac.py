"""TorchRL's ``SACLoss`` step written out on plain tensors: forward, hand-derived backward, fused Adam, soft update.

A SAC update at the MuJoCo shapes (256×256 MLPs, batch 256) is about 0.58 GFLOP in some thirty matmuls; around them
TorchRL's ``SACLoss`` + ``Adam`` + ``SoftUpdate`` adds TensorDict bookkeeping, ``vmap`` over the twin critics, the
autograd graph and the optimiser's per-parameter Python (``benchmarks/sac_speed.py`` measures both paths beside
Stable-Baselines3's SAC, with the recipe's tanh critics and with ReLU critics as SB3's;
``benchmarks/results/sac_speed.md``).
:class:`WrittenOutSAC` computes the same objective as ``SACLoss.forward`` (torchrl 0.15: SAC v2, two or more Q-nets,
an ``"l2"`` critic loss, learned temperature with ``target_entropy="auto"``, TD(0) target reading
``("next", "terminated")``) and its gradient by hand:

* the actor runs once on ``[observation; next observation]`` (one matmul per layer for both; its 2·action-unit head
  as ``(W hᵀ)ᵀ``, twice as fast as a matmul with 12 output columns);
* the twin critics use the loss's own stacked parameters (``[num_qvalue_nets, out, in]``) with ``torch.baddbmm``,
  on ``[(s, a); (s, ã)]`` together (the critic rows and the actor-loss rows), and the target critics on
  ``(s', a')``; a tanh layer is ``2·sigmoid(2z) − 1`` with the doubling done by the matmul (``alpha=beta=2``);
* the backward pass writes every gradient into one flat buffer (:class:`~torchrl_irl.trainers.backprop.FlatGrads`):
  the critic's weight gradients from the critic rows only (the actor loss reads detached Q-parameters), then the
  action gradient of the actor rows, each row back-propagated through the one critic its ``min`` chose (the rows
  grouped by critic, one matmul per layer and critic: the other critics' share is exactly zero, so this is half
  the work of running them all), then the reparameterised TanhNormal and the actor MLP; the first layers' weight
  gradients (17-23 input columns) as ``(h_inᵀ dz)ᵀ``, the faster orientation at those shapes;
* the step is the optimiser's fused Adam kernel (:class:`~torchrl_irl.trainers.backprop.FusedAdamStep`) and the
  soft update one ``torch._foreach_lerp_``;
* :meth:`WrittenOutSAC.replay_tensors` reads a plain uniform replay's sampled rows straight from its storage tensors
  (the sampler's own index draw), so the expert recipe's step builds no TensorDict batch
  (:meth:`~torchrl_irl.trainers.expert.SACStep.sample_step`).

Measured and left out (``benchmarks/results/sac_speed.md`` has the step against Stable-Baselines3): one fused
first-layer matmul for both critics (the same time as the batched one), ``torch.compile`` of the tanh (about 90 s to
compile here and slower than the sigmoid form), ``torch.tanh`` (about 3.5× the sigmoid form's time at 256 units).

The random draws are SACLoss's, in its order (the next-state actions first, then the current-state ones), so with
the same generator state both paths sample the same actions; ``tests/trainers/test_backprop_sac.py`` checks whole
updates (parameters, Adam state, temperature, target parameters) against ``SACLoss`` + ``Adam`` + ``SoftUpdate``.

Note:
    With ``x = loc + ε·σ``, ``t = tanh x`` (SafeTanh: clamped to ``1 − resolution``, its gradient ``1 − t²``),
    the action ``a = c + h·t`` (``c, h`` from the action bounds) and
    ``log π = Σ_j [−(x − loc)²/(2σ²) − log σ − log √(2π)] − Σ_j 2(log 2 − x − softplus(−2x)) − Σ_j log h_j``:
    the total derivatives are ``∂ log π/∂loc = 2 tanh x`` and ``∂ log π/∂σ = 2ε tanh x − 1/σ`` (the Gaussian
    term's ``x``- and ``loc``-derivatives cancel). For the per-row actor loss ``α log π − min_k Q_k(s, a)``
    weighted by ``w``: ``g_x = −w·∂Q_{k*}/∂a·h·(1 − t²) + w·α·2t``, ``∂/∂loc = g_x``, ``∂/∂σ = ε·g_x − w·α/σ``,
    and ``σ = softplus(raw + b) + σ_min`` gives ``∂σ/∂raw = sigmoid(raw + b)``.
"""

from __future__ import annotations

import math

import torch
import torch.nn.functional as F
from tensordict import TensorDictBase
from torch import nn

from torchrl_irl.trainers.backprop import FlatGrads, FusedAdamStep
from torchrl_irl.trainers.dac_data import AbsorbingQNet

__all__ = [
    "SAC_CHECKED_VERSIONS",
    "WrittenOutSAC",
    "activate",
    "activation_backward_",
    "mlp_layers",
    "tanh_normal_actor_layers",
    "tanh_from_doubled_",
    "weight_grad",
]

# releases this reproduces SACLoss on (tests/trainers/test_backprop_sac.py); elsewhere unsupported() says so
SAC_CHECKED_VERSIONS = {"torch": ("2.13.",), "torchrl": ("0.15.",)}

_ACTIVATIONS = {nn.ReLU: "relu", nn.Tanh: "tanh"}


def mlp_layers(net: nn.Module) -> tuple[list[int], str] | str:
    """``(indices of the Linear layers, activation)`` of a ``Linear, act, ..., Linear`` Sequential, or why not."""
    if not isinstance(net, nn.Sequential):
        return f"expected an nn.Sequential MLP, got {type(net).__name__}"
    if not isinstance(getattr(net, "out_features", 1), int):
        return "the MLP's out_features is a shape"
    children = list(net)
    if len(children) % 2 == 0 or not children:
        return f"expected Linear, act, ..., Linear, got {[type(m).__name__ for m in children]}"
    acts = {type(m) for m in children[1::2]}
    if any(not isinstance(m, nn.Linear) or m.bias is None for m in children[::2]):
        return "expected Linear layers with biases at even positions"
    if len(acts) > 1 or not acts <= set(_ACTIVATIONS):
        return f"activations {[a.__name__ for a in acts]} (supported: one of ReLU, Tanh throughout)"
    for m in [net, *children]:
        if m._forward_hooks or m._forward_pre_hooks or m._backward_hooks:
            return f"{type(m).__name__} has hooks"
    return list(range(0, len(children), 2)), _ACTIVATIONS[acts.pop()] if acts else "tanh"


def tanh_normal_actor_layers(actor: nn.Module) -> tuple[list[int], str] | str:
    """:func:`mlp_layers` of the MLP inside :func:`~torchrl_irl.networks.make_actor`'s continuous actor
    (``ProbabilisticActor(TensorDictModule(Sequential(MLP, NormalParamExtractor), [obs] -> [loc, scale]),
    TanhNormal(low, high))``, biased-softplus scale, no hooks), or why ``actor`` is not one."""
    from tensordict.nn import NormalParamExtractor
    from tensordict.nn.utils import biased_softplus
    from torchrl.modules import TanhNormal

    mods = getattr(actor, "module", None)
    if mods is None or len(mods) != 2 or len(mods[0].in_keys) != 1:
        return "the actor is not ProbabilisticActor(TensorDictModule(net, [observation]), TanhNormal)"
    prob = mods[1]
    if prob.distribution_class is not TanhNormal or set(prob.distribution_kwargs) != {"low", "high"}:
        return "the actor's distribution is not TanhNormal(low, high) with default options"
    if list(mods[0].out_keys) != ["loc", "scale"] or list(prob.in_keys) != ["loc", "scale"]:
        return "the actor does not map its network to (loc, scale)"
    net = mods[0].module
    if not (isinstance(net, nn.Sequential) and len(net) == 2 and type(net[1]) is NormalParamExtractor):
        return "the actor network is not Sequential(MLP, NormalParamExtractor)"
    mapping = net[1].scale_mapping
    if type(mapping) is not biased_softplus or mapping.min_val < net[1].scale_lb:
        return "the actor's scale mapping is not biased_softplus with min_val >= scale_lb"
    if net._forward_hooks or net._forward_pre_hooks or net[1]._forward_hooks:
        return "the actor has hooks"
    layers = mlp_layers(net[0])
    if isinstance(layers, str):
        return f"actor: {layers}"
    return layers


def activate(h: torch.Tensor, kind: str) -> torch.Tensor:
    """ReLU or tanh in place; tanh as ``2·sigmoid(2h) − 1`` (within 2e-7 of ``torch.tanh``, whose CPU kernel is
    about four times slower: at 256 units tanh would cost a third of the critics' matmul time)."""
    if kind == "relu":
        return h.relu_()
    return torch.sigmoid_(h.mul_(2.0)).mul_(2.0).sub_(1.0)


def weight_grad(dz: torch.Tensor, h_in: torch.Tensor, out: torch.Tensor) -> torch.Tensor:
    """``dzᵀ h_in`` into ``out`` (``[..., out, in]``; batched over critics for 3-d inputs). A narrow input (the
    first layers: observation and action, 17-23 columns) as ``(h_inᵀ dz)ᵀ``, twice as fast at these shapes."""
    mm = torch.bmm if dz.dim() == 3 else torch.mm
    if h_in.shape[-1] >= 64:
        return mm(dz.transpose(-1, -2), h_in, out=out)
    return out.copy_(mm(h_in.transpose(-1, -2), dz).transpose(-1, -2))


def tanh_from_doubled_(h2: torch.Tensor) -> torch.Tensor:
    """``tanh z`` in place from ``h2 = 2z`` (:func:`activate`'s ``2·sigmoid(2z) − 1`` without its doubling pass)."""
    return torch.sigmoid_(h2).mul_(2.0).sub_(1.0)


def activation_backward_(grad: torch.Tensor, out: torch.Tensor, kind: str) -> torch.Tensor:
    """``∂L/∂z`` from ``∂L/∂h`` (``grad``, overwritten) and the activation's output ``h``."""
    if kind == "relu":
        return torch.ops.aten.threshold_backward.grad_input(grad, out, 0.0, grad_input=grad)
    return torch.ops.aten.tanh_backward.grad_input(grad, out, grad_input=grad)


class WrittenOutSAC:
    """One ``SACLoss`` + ``Adam`` + ``SoftUpdate`` step on plain tensors, for the SAC configurations the recipes use.

    The actor is :func:`~torchrl_irl.networks.make_actor`'s continuous one (an MLP → ``NormalParamExtractor`` with
    a biased-softplus scale → ``TanhNormal`` bounded by the action spec); each critic an MLP on
    ``cat(observation, action)`` (:func:`~torchrl_irl.networks.make_qvalue`) or DAC's
    :class:`~torchrl_irl.trainers.dac_data.AbsorbingQNet` (the action multiplied by ``1 − indicator``). The
    parameters, optimiser state and target parameters are the loss's, optimiser's and updater's own: a checkpoint
    of ``loss``/``optim`` is the same whichever path stepped it.

    Args:
        loss: the ``SACLoss`` (``reduction="mean"`` or ``"none"``) with its TD(0) value estimator.
        optimizer: ``torch.optim.Adam`` over ``loss.parameters()`` in that order.
        target_update: the loss's ``SoftUpdate``.

    Raises:
        TypeError: for anything else (:meth:`unsupported` says why; the callers then use ``SACLoss``).
    """

    def __init__(
        self, loss: nn.Module, optimizer: torch.optim.Optimizer, target_update: object, *, fuse_adam: bool = True
    ) -> None:
        reason = self.unsupported(loss, optimizer, target_update)
        if reason is not None:
            raise TypeError(f"WrittenOutSAC: {reason}.")
        self.loss, self.optimizer, self.target_update = loss, optimizer, target_update
        named = dict(loss.named_parameters())
        buffers = dict(loss.named_buffers())
        actor_net = loss.actor_network.module[0].module
        self.actor_idx, self.actor_act = mlp_layers(actor_net[0])
        prefix = "actor_network_params.module.0.module.0."
        self.actor_params = [named[f"{prefix}{i}.{n}"] for i in self.actor_idx for n in ("weight", "bias")]
        extractor = actor_net[1]
        self.scale_bias = float(extractor.scale_mapping.bias)
        self.scale_min = float(extractor.scale_mapping.min_val)
        self.q_prefix, q_mlp, self.absorbing_q = self._q_structure(loss.qvalue_network.module)
        self.q_idx, self.q_act = mlp_layers(q_mlp)
        self.q_params = [
            named[f"qvalue_network_params.{self.q_prefix}{i}.{n}"] for i in self.q_idx for n in ("weight", "bias")
        ]
        self.q_targets = [
            buffers[f"target_qvalue_network_params.{self.q_prefix}{i}.{n}"]
            for i in self.q_idx
            for n in ("weight", "bias")
        ]
        self.log_alpha = loss.log_alpha
        self.params = list(optimizer.param_groups[0]["params"])
        self.grads = FlatGrads(self.params)
        self.grad_actor = self.grads.of(self.actor_params)
        self.grad_q = self.grads.of(self.q_params)
        (self.grad_log_alpha,) = self.grads.of([self.log_alpha])
        keys = loss.tensor_keys
        self.action_key, self.reward_key, self.terminated_key = keys.action, keys.reward, keys.terminated
        self.priority_weight_key = keys.priority_weight
        self.actor_in = loss.actor_network.module[0].in_keys[0]
        self.q_obs_key = loss.qvalue_network.in_keys[0]
        dist_kwargs = loss.actor_network.module[1].distribution_kwargs
        low, high = dist_kwargs["low"], dist_kwargs["high"]
        self.affine = bool((high != 1.0).any() or (low != -1.0).any())
        device, dtype = self.log_alpha.device, self.log_alpha.dtype
        self.act_loc = ((high + low) / 2).to(device, dtype)
        self.act_scale = ((high - low) / 2).to(device, dtype)
        self.log_act_scale_sum = self.act_scale.abs().log().sum() if self.affine else None
        self.target_entropy = loss.target_entropy
        self.gamma = loss.value_estimator.gamma
        self.tau = 1 - target_update.eps  # SoftUpdate: target.lerp_(source, 1 - eps)
        self.lim = 1.0 - torch.finfo(dtype).resolution
        self.log_sqrt_2pi = math.log(math.sqrt(2 * math.pi))
        if fuse_adam and not optimizer.param_groups[0].get("fused"):
            # how Adam computes its step, not what it computes; a checkpoint from an unfused Adam reloads fused=None
            optimizer.param_groups[0]["fused"] = True
        self._adam = None if FusedAdamStep.unsupported(optimizer) else FusedAdamStep(optimizer)
        self._group = optimizer.param_groups[0]
        # Work buffers reused from step to step: a fresh 1 MB activation is a fresh mmap'd block whose pages fault in
        # on first touch, which on a loaded machine cost as much as the matmul writing it.
        self._buffers: dict[tuple[str, int], torch.Tensor] = {}

    @staticmethod
    def _q_structure(module: nn.Module) -> tuple[str, nn.Module, bool]:
        if isinstance(module, AbsorbingQNet):
            return "module.mlp.", module.mlp, True
        return "module.", module, False

    @staticmethod
    def unsupported(loss: nn.Module, optimizer: torch.optim.Optimizer, target_update: object) -> str | None:
        """Why this ``SACLoss``/optimiser/updater is not covered (``None`` if it is)."""
        import torchrl
        from torchrl.objectives import SACLoss, SoftUpdate
        from torchrl.objectives.value import TD0Estimator

        for name, mod in (("torch", torch), ("torchrl", torchrl)):
            if not mod.__version__.startswith(SAC_CHECKED_VERSIONS[name]):
                return (
                    f"{name} {mod.__version__} is not among the checked releases {SAC_CHECKED_VERSIONS[name]} "
                    "(run tests/trainers/test_backprop_sac.py and extend SAC_CHECKED_VERSIONS)"
                )
        if type(loss) is not SACLoss:
            return f"{type(loss).__name__} is not torchrl's SACLoss"
        if loss._version != 2:
            return "SACLoss with a value network (SAC v1)"
        checks = {
            "loss_function": (loss.loss_function, "l2"),
            "fixed_alpha": (loss.fixed_alpha, False),
            "delay_actor": (loss.delay_actor, False),
            "delay_qvalue": (loss.delay_qvalue, True),
            "skip_done_states": (loss.skip_done_states, False),
            "min/max_alpha": ((loss.min_log_alpha, loss.max_log_alpha), (None, None)),
        }
        for key, (got, want) in checks.items():
            if got != want:
                return f"SACLoss {key}={got!r} (supported: {want!r})"
        if loss.reduction not in ("mean", "none"):
            return f"SACLoss reduction={loss.reduction!r} (supported: 'mean', 'none')"
        if loss.use_prioritized_weights is True:
            return "prioritised-replay weights"
        if type(loss.value_estimator) is not TD0Estimator:
            return f"value estimator {type(loss.value_estimator).__name__} (supported: TD0Estimator)"
        keys = loss.tensor_keys
        if isinstance(keys.action, (tuple, list)) and len(keys.action) != 1 or isinstance(keys.log_prob, list):
            return "composite actions"
        # the actor: TensorDictModule(Sequential(MLP, NormalParamExtractor), [obs] -> [loc, scale]) -> TanhNormal
        layers = tanh_normal_actor_layers(loss.actor_network)
        if isinstance(layers, str):
            return layers
        # the critics: MLP(cat(obs, action)) or AbsorbingQNet, reading [observation key, action]
        q_net = loss.qvalue_network
        if (
            len(q_net.in_keys) != 2
            or q_net.in_keys[1] != keys.action
            or list(q_net.out_keys) != [keys.state_action_value]
        ):
            return "the critic does not read (observation, action) and write state_action_value"
        prefix, q_mlp, _ = WrittenOutSAC._q_structure(q_net.module)
        if q_mlp is q_net.module and type(q_net.module).__name__ != "MLP":
            return f"the critic module {type(q_net.module).__name__} is not an MLP or AbsorbingQNet"
        q_layers = mlp_layers(q_mlp)
        if isinstance(q_layers, str):
            return f"critic: {q_layers}"
        if q_mlp[q_layers[0][-1]].out_features != 1:
            return "the critic has more than one output"
        named = dict(loss.named_parameters())
        expected = ["log_alpha"]
        expected += [f"actor_network_params.module.0.module.0.{i}.{n}" for i in layers[0] for n in ("weight", "bias")]
        expected += [f"qvalue_network_params.{prefix}{i}.{n}" for i in q_layers[0] for n in ("weight", "bias")]
        if list(named) != expected:
            return f"the loss's parameters are {list(named)}, expected {expected}"
        # the optimiser: Adam over loss.parameters() in that order
        if type(optimizer) is not torch.optim.Adam or len(optimizer.param_groups) != 1:
            return "the optimiser is not torch.optim.Adam with one parameter group"
        group = optimizer.param_groups[0]
        if [id(p) for p in group["params"]] != [id(p) for p in named.values()]:
            return "the optimiser's parameters are not loss.parameters() in that order"
        if group.get("amsgrad") or group.get("maximize") or group.get("capturable") or group.get("differentiable"):
            return "Adam with amsgrad/maximize/capturable/differentiable"
        if optimizer._optimizer_step_pre_hooks or optimizer._optimizer_step_post_hooks:
            return "optimiser step hooks are registered"
        if len({(p.dtype, p.device) for p in named.values()}) != 1:
            return "parameters of several dtypes or devices"
        # the target update: SoftUpdate of exactly the critics
        if type(target_update) is not SoftUpdate or target_update.loss_module is not loss:
            return "the target update is not the loss's SoftUpdate"
        sources = [k for k in target_update._sources.keys(True, True)]
        want = [
            ("qvalue_network_params", *prefix.rstrip(".").split("."), str(i), n)
            for i in q_layers[0]
            for n in ("weight", "bias")
        ]
        if sorted(map(str, sources)) != sorted(map(str, want)):
            return f"the SoftUpdate moves {sources}, expected the critics' {want}"
        return None

    # ------------------------------------------------------------------------------------------------------------

    def batch_tensors(self, batch: TensorDictBase) -> dict[str, torch.Tensor]:
        """The tensors one step reads from a replay batch (``[B]`` TensorDict).

        Raises:
            ValueError: the batch carries prioritised-replay weights, which ``SACLoss`` would apply and this step
                does not.
        """
        if self.loss.use_prioritized_weights and self.priority_weight_key in batch.keys():
            raise ValueError(
                f"WrittenOutSAC: the batch carries {self.priority_weight_key!r} (prioritised replay); SACLoss weights "
                "its losses by them and the written-out step does not. Use sac_fast_path=false with a prioritised "
                "replay."
            )
        nxt = batch.get("next")
        out = {
            "obs": batch.get(self.actor_in),
            "action": batch.get(self.action_key),
            "next_obs": nxt.get(self.actor_in),
            "reward": nxt.get(self.reward_key),
            "terminated": nxt.get(self.terminated_key),
        }
        if self.q_obs_key != self.actor_in:
            out["q_obs"], out["next_q_obs"] = batch.get(self.q_obs_key), nxt.get(self.q_obs_key)
        return out

    def _q_input(self, q_obs: torch.Tensor, action: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor | None]:
        if self.absorbing_q:  # AbsorbingQNet: the action times (1 − indicator)
            real = 1 - q_obs[..., -1:]
            return torch.cat([q_obs, action * real], -1), real
        return torch.cat([q_obs, action], -1), None

    def _buf(self, name: str, index: int, shape: tuple[int, ...], like: torch.Tensor) -> torch.Tensor:
        buf = self._buffers.get((name, index))
        if buf is None or buf.shape != shape:
            buf = self._buffers[(name, index)] = like.new_empty(shape)
        return buf

    def _q_forward(
        self, x: torch.Tensor, params: list[torch.Tensor], name: str
    ) -> tuple[torch.Tensor, list[torch.Tensor]]:
        """The stacked critics on ``x`` ([B, in], shared by all critics): ``([K, B, 1], layer inputs)``."""
        k = params[0].shape[0]
        h = x.unsqueeze(0).expand(k, *x.shape)
        inputs = []
        last = len(params) // 2 - 1
        for i in range(last + 1):
            inputs.append(h)
            w = params[2 * i]
            out = self._buf(name, i, (k, x.shape[0], w.shape[1]), x) if i < last else None
            if i < last and self.q_act == "tanh":  # 2z straight from the matmul (exact: a power of two)
                h = torch.baddbmm(params[2 * i + 1].unsqueeze(1), h, w.transpose(1, 2), beta=2.0, alpha=2.0, out=out)
                h = tanh_from_doubled_(h)
            else:
                h = torch.baddbmm(params[2 * i + 1].unsqueeze(1), h, w.transpose(1, 2), out=out)
                if i < last:
                    h = activate(h, self.q_act)
        return h, inputs

    def _q_action_grad(
        self, q_inputs: list[torch.Tensor], argmin: torch.Tensor, w: torch.Tensor, b: int, action_dim: int
    ) -> torch.Tensor:
        """``∂/∂ã Σ_r −w_r min_k Q_k(s_r, ã_r)`` ([B, action_dim]): row ``r`` back-propagated through critic
        ``argmin_r`` only, the rows grouped by critic (one matmul per layer and critic on its own rows: half the
        work of both critics on all rows, whose other half is zeros)."""
        qp, act = self.q_params, self.q_act
        order = torch.argsort(argmin, stable=True)
        counts = torch.bincount(argmin, minlength=qp[0].shape[0]).tolist()
        rows_all = order + b  # the actor rows' places in the critics' [K, 2B, ...] activations
        neg_w = w.neg()[order].unsqueeze(-1)
        d_sorted_t = w.new_empty((action_dim, b))
        start = 0
        for j, n in enumerate(counts):
            if n == 0:
                continue
            rows = rows_all[start : start + n]
            dz = neg_w[start : start + n]  # [n, 1]: ∂/∂Q_j of the rows whose min is critic j
            for i in range(len(qp) // 2 - 1, 0, -1):
                weight = qp[2 * i][j]  # [out, in]
                h = q_inputs[i][j].index_select(0, rows)
                dh = dz * weight if weight.shape[0] == 1 else dz @ weight
                dz = activation_backward_(dh, h, act)
            # (W_aᵀ dzᵀ)ᵀ: a matmul with 6 output columns is three times slower than its transpose
            torch.mm(qp[0][j][:, -action_dim:].t(), dz.t(), out=d_sorted_t[:, start : start + n])
            start += n
        return w.new_empty((b, action_dim)).index_copy_(0, order, d_sorted_t.t())

    def compute(
        self, data: dict[str, torch.Tensor], actor_weight: torch.Tensor | None = None
    ) -> tuple[torch.Tensor, dict[str, torch.Tensor]]:
        """SACLoss's ``loss_actor + loss_qvalue + loss_alpha`` and its gradient, written into the ``.grad`` buffer.

        Why it is long: one algorithm written as one sequence of steps; split, its order would be harder to check against the paper.

        ``actor_weight`` ([B], summing to one) weights the per-row actor and temperature losses (``None``: the mean,
        SACLoss's ``reduction="mean"``); the critic loss is always the mean over rows of the sum over critics.
        Call under ``torch.no_grad()``. Returns ``(total, diagnostics)`` (SACLoss's keys, reduced).
        """
        obs, next_obs = data["obs"], data["next_obs"]
        b = obs.shape[0]
        alpha = self.log_alpha.exp()
        # -- the actor on [s; s'] -----------------------------------------------------------------------------
        h = torch.cat([obs, next_obs], 0)
        actor_inputs = []
        p = self.actor_params
        last = len(p) // 2 - 1
        for i in range(last + 1):
            actor_inputs.append(h)
            if i < last:
                out = self._buf("actor", i, (h.shape[0], p[2 * i].shape[0]), h)
                h = activate(torch.addmm(p[2 * i + 1], h, p[2 * i].t(), out=out), self.actor_act)
            else:  # the head (2·action units) as (W hᵀ)ᵀ: a matmul with 12 output columns is twice as slow
                h = torch.addmm(p[2 * i + 1].unsqueeze(1), p[2 * i], h.t()).t()
        loc, raw = h.chunk(2, -1)
        sig = torch.sigmoid(raw + self.scale_bias)
        scale = F.softplus(raw + self.scale_bias) + self.scale_min  # ≥ scale_lb: the extractor's clamp is a no-op
        eps = loc.new_empty(loc.shape)  # row-major, as SACLoss fills it (loc is a transposed view)
        eps[b:].normal_()  # SACLoss draws the next-state actions (the target) first
        eps[:b].normal_()
        x = loc + eps * scale
        t = x.tanh().clamp_(-self.lim, self.lim)
        action_new = self.act_loc + self.act_scale * t if self.affine else t
        normal = -((x - loc) ** 2) / (2 * scale**2) - scale.log() - self.log_sqrt_2pi
        ladj = 2.0 * (math.log(2.0) - x - F.softplus(-2.0 * x))
        log_prob = normal.sum(-1) - ladj.sum(-1)
        if self.affine:
            log_prob = log_prob - self.log_act_scale_sum
        lp_cur, lp_next = log_prob[:b], log_prob[b:]
        # -- the TD(0) target from the target critics -----------------------------------------------------------
        q_next_obs = data.get("next_q_obs", next_obs)
        x_next, _ = self._q_input(q_next_obs, action_new[b:])
        q_next, _ = self._q_forward(x_next, self.q_targets, "target")
        next_value = (q_next - alpha * lp_next.unsqueeze(-1)).min(0)[0]  # [B, 1]
        not_terminated = (~data["terminated"]).int()
        target = (data["reward"] + self.gamma * not_terminated * next_value).squeeze(-1)
        # -- the critics on [(s, a); (s, ã)] ------------------------------------------------------------------
        q_obs = data.get("q_obs", obs)
        x_data, _ = self._q_input(q_obs, data["action"])
        x_pi, real_pi = self._q_input(q_obs, action_new[:b])
        xq = torch.cat([x_data, x_pi], 0)
        q, q_inputs = self._q_forward(xq, self.q_params, "q")
        q = q.squeeze(-1)  # [K, 2B]
        q_data, q_pi = q[:, :b], q[:, b:]
        diff = q_data - target
        loss_qvalue = diff.square().sum(0).mean()
        min_q, argmin = q_pi.min(0)
        w = actor_weight if actor_weight is not None else obs.new_full((b,), 1.0 / b)
        loss_actor = ((alpha * lp_cur - min_q) * w).sum()
        loss_alpha = (-self.log_alpha * (lp_cur + self.target_entropy) * w).sum()
        # -- critic backward: the weight gradients from the critic rows ----------------------------------------
        gq, qp = self.grad_q, self.q_params
        n_layers = len(qp) // 2
        dz = torch.mul(diff, 2.0 / b).unsqueeze(-1)  # [K, B, 1]
        for i in range(n_layers - 1, -1, -1):
            h_in = q_inputs[i][:, :b]
            weight_grad(dz, h_in, gq[2 * i])
            torch.sum(dz, 1, out=gq[2 * i + 1])
            if i > 0:  # the output layer (one unit) as a broadcast product: bmm with an inner size of 1 is slow
                dh = self._buf("q_grad", i, h_in.shape, h_in)
                if qp[2 * i].shape[1] == 1:
                    torch.mul(dz, qp[2 * i], out=dh)
                else:
                    torch.bmm(dz, qp[2 * i], out=dh)
                dz = activation_backward_(dh, h_in, self.q_act)
        # -- ... and ∂/∂ã of the actor rows, each through the critic its min chose (the others' gradient is zero) --
        d_action = self._q_action_grad(q_inputs, argmin, w, b, action_new.shape[-1])
        if real_pi is not None:
            d_action = d_action * real_pi
        # -- actor backward -------------------------------------------------------------------------------------
        wa = (w * alpha).unsqueeze(-1)
        t_cur = t[:b]
        d_t = d_action * self.act_scale if self.affine else d_action
        d_loc = d_t * (1 - t_cur.square()) + wa * (2.0 * t_cur)
        d_scale = eps[:b] * d_loc - wa / scale[:b]
        d_out = torch.cat([d_loc, d_scale * sig[:b]], -1)
        ga = self.grad_actor
        dz = d_out
        for i in range(last, -1, -1):
            h_in = actor_inputs[i][:b]
            weight_grad(dz, h_in, ga[2 * i])
            torch.sum(dz, 0, out=ga[2 * i + 1])
            if i > 0:
                dh = torch.mm(dz, p[2 * i], out=self._buf("actor_grad", i, h_in.shape, h_in))
                dz = activation_backward_(dh, h_in, self.actor_act)
        self.grad_log_alpha.copy_(-((lp_cur + self.target_entropy) * w).sum())  # ∂loss_alpha/∂log α
        total = loss_actor + loss_qvalue + loss_alpha
        diag = {
            "loss_actor": loss_actor,
            "loss_qvalue": loss_qvalue,
            "loss_alpha": loss_alpha,
            "alpha": alpha,
            "entropy": -lp_cur.mean(),
        }
        return total, diag

    def apply(self, max_grad_norm: float | None = None) -> None:
        """Clip (optional), Adam on the written gradients, soft-update the target critics."""
        if self.optimizer.param_groups[0] is not self._group:  # load_state_dict replaced the group and state
            self.refresh()
        self.grads.install()
        if max_grad_norm is not None:
            self.grads.clip_norm_(max_grad_norm)
        if self._adam is not None:
            self._adam.step()
        else:
            self.optimizer.step()
        torch._foreach_lerp_(self.q_targets, self.q_params, self.tau)

    def step(self, batch: TensorDictBase, max_grad_norm: float | None = None) -> dict[str, torch.Tensor]:
        """One full update on a replay batch (``SACLoss(reduction="mean")``'s); returns the detached diagnostics."""
        return self.step_tensors(self.batch_tensors(batch), max_grad_norm)

    def step_tensors(
        self, data: dict[str, torch.Tensor], max_grad_norm: float | None = None
    ) -> dict[str, torch.Tensor]:
        """:meth:`step` on :meth:`batch_tensors`' (or :meth:`replay_tensors`') tensors."""
        with torch.no_grad():
            _, diag = self.compute(data)
            self.apply(max_grad_norm)
        return diag

    def replay_tensors(self, replay: object) -> dict[str, torch.Tensor] | None:
        """``batch_tensors(replay.sample())`` read straight from the storage's tensors, or ``None`` where the replay
        is not the plain kind this covers (then sample it as usual).

        For a ``ReplayBuffer`` with a ``RandomSampler`` over a filled ``TensorStorage`` (``LazyTensorStorage``) and
        no transform: the same index draw as the sampler's (``storage._rand_given_ndim``, the same generator calls,
        so the same rows), then one index per tensor the step reads instead of the TensorDict batch of every key
        (tested equal).
        """
        from torchrl.data import ReplayBuffer, TensorStorage
        from torchrl.data.replay_buffers.samplers import RandomSampler

        storage = getattr(replay, "_storage", None)
        plain = (
            type(replay) is ReplayBuffer
            and type(replay._sampler) is RandomSampler
            and isinstance(storage, TensorStorage)
            and getattr(storage, "initialized", False)
            and storage.ndim == 1
            and isinstance(replay._batch_size, int)
            and not (replay._transform is not None and len(replay._transform))
            and getattr(replay, "_sample_unit", None) is None
            and not getattr(replay._writer, "tracks_generations", False)
            and not getattr(replay, "_prefetch", None)
            and len(storage) > 0
        )
        if not plain:
            return None
        td = storage._storage
        keys = {"obs": self.actor_in, "action": self.action_key}
        keys |= {"next_obs": ("next", self.actor_in), "reward": ("next", self.reward_key)}
        keys["terminated"] = ("next", self.terminated_key)
        if self.q_obs_key != self.actor_in:
            keys |= {"q_obs": self.q_obs_key, "next_q_obs": ("next", self.q_obs_key)}
        if self.loss.use_prioritized_weights and self.priority_weight_key in td.keys():
            return None  # batch_tensors refuses it, with its message
        index = storage._rand_given_ndim(replay._batch_size)
        return {name: td.get(key)[index] for name, key in keys.items()}

    def refresh(self) -> None:
        """After ``optimizer.load_state_dict`` (also noticed by :meth:`apply`): re-read the group and state."""
        self._group = self.optimizer.param_groups[0]
        if self._adam is not None:
            self._group["fused"] = True
            self._adam.refresh()
