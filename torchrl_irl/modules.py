"""Plain-tensor views of TorchRL actors and the distribution helpers every policy optimiser shares.

* :class:`TensorActor` -- a ``make_actor``-style ``ProbabilisticActor`` called on plain tensors (the lean
  collector's per-step policy call, the PPO fast path's minibatch loss, GCL's trajectory log-densities);
* :func:`analytic_kl`, :func:`analytic_entropy` -- closed forms through tanh/affine output transforms (TRPO's
  trust region, the policy entropy every update logs);
* :class:`TanhMLP` -- a TorchRL ``MLP`` of ``Linear``/``Tanh`` layers on plain tensors, with its backward pass
  written out (the PPO and value-fit steps of :mod:`torchrl_irl.trainers.updates`, the collector's policy call);
* :func:`policy_log_prob`, :func:`check_stochastic_actor` -- ``log π(a|s)`` of stored actions under the current
  policy with tanh-bound actions clamped (AIRL's discriminator and ``LearnedReward(form="airl")``).

This module sits just above :mod:`torchrl_irl.envs` and :mod:`torchrl_irl.networks`: it imports nothing else
from the library, so data, rewards, objectives and trainers can all use it.
"""

from __future__ import annotations

import math
from collections.abc import Callable

import torch
import torch.nn.functional as F
from tensordict import TensorDictBase
from tensordict.nn import ProbabilisticTensorDictSequential, TensorDictModule, TensorDictModuleBase
from tensordict.utils import NestedKey
from torch import distributions as D
from torch import nn
from torchrl.modules.distributions import Delta, TanhDelta, TanhNormal

__all__ = [
    "TanhMLP",
    "TensorActor",
    "analytic_entropy",
    "analytic_kl",
    "check_stochastic_actor",
    "clamp_to_bounds",
    "policy_log_prob",
]


def clamp_to_bounds(
    dist: D.Distribution, action: torch.Tensor, batch_shape: torch.Size, action_bound_eps: float
) -> tuple[torch.Tensor, torch.Tensor]:
    """Actions of a tanh-squashed Gaussian clamped to within ``action_bound_eps·(high − low)`` of its bounds.

    An action on a tanh bound has ``log π = −∞`` (the inverse tanh diverges); expert demos often hold such
    actions. Returns ``(action, clamped)`` where ``clamped`` marks the rows (leading dimensions) that moved; for
    other distributions the action is returned unchanged with an all-false mask. Then drops trailing singleton
    dimensions an integer-index action carries beyond the distribution's shape.
    """
    lead = tuple(batch_shape)
    clamped = torch.zeros(lead, dtype=torch.bool, device=action.device)
    if isinstance(dist, TanhNormal) and action.is_floating_point():
        low, high = dist.low.to(action), dist.high.to(action)
        margin = action_bound_eps * (high - low)
        lo, hi = low + margin, high - margin
        clamped = ((action < lo) | (action > hi)).reshape(*lead, -1).any(-1)
        action = torch.maximum(torch.minimum(action, hi), lo)
    # An integer-index action stored as [*batch, 1] for a categorical policy must lose its trailing 1, or
    # log_prob broadcasts it against the batch.
    expected_ndim = len(dist.batch_shape) + len(dist.event_shape)
    while action.ndim > expected_ndim and action.shape[-1] == 1:
        action = action.squeeze(-1)
    return action, clamped


# --------------------------------------------------------------------------------------------------------------
# Distribution helpers
# --------------------------------------------------------------------------------------------------------------


def _strip_transforms(dist: D.Distribution) -> D.Distribution:
    while isinstance(dist, D.TransformedDistribution):
        dist = dist.base_dist
    return dist


def analytic_kl(p: D.Distribution, q: D.Distribution) -> torch.Tensor:
    """Per-sample analytic :math:`D_{KL}(p \\| q)`, through invertible output transforms such as tanh.

    Note:
        KL divergence is invariant under a shared invertible map: if :math:`a = f(u)` with the same bijection
        :math:`f` under both distributions, the Jacobian terms cancel in :math:`\\log p(a) - \\log q(a)` and
        :math:`D_{KL}(f_\\# p \\| f_\\# q) = D_{KL}(p \\| q)`. Two :class:`~torchrl.modules.TanhNormal`\\ s from the
        same actor (same tanh and the same affine rescaling to the action bounds) therefore have exactly the KL of
        their base Gaussians, in closed form. This function strips the transforms of both arguments, so it must
        only be given two distributions built by the same actor.

    Raises:
        TypeError: if only one of the two distributions is transformed, or they are of different classes.
        NotImplementedError: if torch has no closed form for the base pair.
    """
    if isinstance(p, D.TransformedDistribution) or isinstance(q, D.TransformedDistribution):
        if type(p) is not type(q):
            raise TypeError(
                f"analytic_kl: expected two distributions of the same class from the same actor, got "
                f"{type(p).__name__} and {type(q).__name__}."
            )
        return D.kl_divergence(_strip_transforms(p), _strip_transforms(q))
    return D.kl_divergence(p, q)


def analytic_entropy(dist: D.Distribution) -> torch.Tensor:
    """Per-sample entropy: closed form when torch has one, else that of the base of a transformed distribution.

    For a :class:`~torchrl.modules.TanhNormal` (no closed form) this is the entropy of the pre-tanh Gaussian,
    :math:`\\sum_i \\log \\sigma_i + \\tfrac12 \\log(2\\pi e)`, which is what a state-independent log-std controls;
    the squashed entropy is lower by :math:`\\mathbb{E}[-\\log|\\partial a / \\partial u|]`.
    """
    try:
        return dist.entropy()
    except NotImplementedError:
        base = _strip_transforms(dist)
        if base is dist:
            raise
        return base.entropy()


_DETERMINISTIC = (Delta, TanhDelta)


def check_stochastic_actor(actor: object, *, who: str = "AIRL") -> None:
    """Raise unless ``actor`` is a probabilistic TensorDict module whose distribution has a density.

    AIRL's discriminator ``D = exp(f) / (exp(f) + π(a|s))`` needs ``log π(a|s)``: a deterministic policy (a
    plain ``TensorDictModule``, or a ``Delta`` / ``TanhDelta`` actor) has none.

    Raises:
        TypeError: naming what was given and how to get a stochastic actor.
    """
    fix = (
        "Use a stochastic actor such as torchrl_irl.networks.make_actor(...) (a ProbabilisticActor with a "
        "TanhNormal or categorical distribution)."
    )
    if not isinstance(actor, TensorDictModuleBase) or not hasattr(actor, "get_dist"):
        raise TypeError(
            f"{who}: the policy must be probabilistic (AIRL's logit is f(s,a,s') − log π(a|s)), got a "
            f"{type(actor).__name__} without get_dist, i.e. a deterministic policy. {fix}"
        )
    for module in actor.modules():
        dist_cls = getattr(module, "distribution_class", None)
        if isinstance(dist_cls, type) and issubclass(dist_cls, _DETERMINISTIC):
            raise TypeError(
                f"{who}: the policy's distribution is {dist_cls.__name__}, a deterministic policy with no density, "
                f"so log π(a|s) is undefined (AIRL's logit is f(s,a,s') − log π(a|s)). {fix}"
            )


def policy_log_prob(
    actor: TensorDictModuleBase,
    tensordict: TensorDictBase,
    *,
    action_key: NestedKey = "action",
    action_bound_eps: float = 1e-6,
) -> tuple[torch.Tensor, torch.Tensor]:
    """``log π(a|s)`` of the actions in ``tensordict`` under the actor's *current* distribution.

    For a tanh-squashed Gaussian an action on the bound has ``log π = −∞`` (the inverse tanh diverges); such
    actions -- common in expert demos -- are clamped to within ``action_bound_eps·(high − low)`` of the bound
    first, and reported.

    Args:
        actor: a probabilistic actor (``get_dist``), e.g. :func:`torchrl_irl.networks.make_actor`.
        tensordict: holds the actor's ``in_keys`` and ``action_key``; any batch shape. Not modified.

    Keyword Args:
        action_key: where the actions are.
        action_bound_eps: relative distance to the tanh bounds actions are clamped to.

    Returns:
        ``(log_prob, clamped)``, both of the batch shape: the log-probabilities (with the actor's autograd
        graph, wrap the call in ``torch.no_grad()`` if unwanted) and a bool mask of the clamped actions.

    Examples:
        >>> import torch
        >>> from tensordict import TensorDict
        >>> from torchrl_irl.envs import make_env
        >>> from torchrl_irl.networks import make_actor
        >>> actor = make_actor(make_env("Pendulum-v1").action_spec, 3, hidden_sizes=(16,))
        >>> td = TensorDict({"observation": torch.randn(4, 3), "action": torch.tensor([[2.0], [0.0], [-2.0], [1.0]])}, [4])
        >>> log_prob, clamped = policy_log_prob(actor, td)
        >>> bool(log_prob.isfinite().all()), clamped.tolist()
        (True, [True, False, True, False])
    """
    batch = tensordict.batch_size
    missing = [k for k in actor.in_keys if k not in tensordict.keys(True)]
    if missing:
        raise KeyError(
            f"policy_log_prob: the actor reads {list(actor.in_keys)} but {missing} are missing from the data "
            f"(keys: {sorted(map(str, tensordict.keys(True, True)))}). Give expert demos the same observation keys "
            "as the agent's (e.g. ObsNormStats.apply(demos) for 'observation_norm')."
        )
    action = tensordict.get(action_key, None)
    if action is None:
        raise KeyError(f"policy_log_prob: no action under {action_key!r}; pass action_key=... or set_keys(action=...).")
    dist = actor.get_dist(tensordict.select(*actor.in_keys).copy())
    action, clamped = clamp_to_bounds(dist, action, batch, action_bound_eps)
    log_prob = dist.log_prob(action)
    if log_prob.numel() != batch.numel():
        raise ValueError(
            f"policy_log_prob: expected one log-probability per transition (batch {tuple(batch)}), got shape "
            f"{tuple(log_prob.shape)} for actions of shape {tuple(action.shape)}; check the action layout against "
            "the actor's distribution."
        )
    return log_prob.reshape(batch), clamped


# --------------------------------------------------------------------------------------------------------------
# The actor on plain tensors
# --------------------------------------------------------------------------------------------------------------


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

    def output(self, x: torch.Tensor) -> torch.Tensor:
        """The network's output alone (no activations kept; with autograd if enabled)."""
        last = len(self.layers) - 1
        for i, layer in enumerate(self.layers):
            x = F.linear(x, layer.weight, layer.bias)
            if i < last:
                x = torch.tanh(x)
        return x

    def jvp(self, inputs: list[torch.Tensor], tangents: list[torch.Tensor]) -> torch.Tensor:
        """Forward-mode derivative of the output along parameter ``tangents`` (ordered as :meth:`parameters`) at the
        :meth:`forward` call that returned ``inputs``: ``Σ_k ∂output/∂θ_k · tangent_k`` (the input held fixed).
        Call under ``torch.no_grad()``."""
        dz = None
        for i, layer in enumerate(self.layers):
            out = torch.addmm(tangents[2 * i + 1], inputs[i], tangents[2 * i].t())  # h_{i-1} V_iᵀ + v_{b_i}
            if dz is not None:  # + (1 − h_{i-1}²) dz_{i-1} W_iᵀ
                out = torch.addmm(out, torch.ops.aten.tanh_backward(dz, inputs[i]), layer.weight.t())
            dz = out
        return dz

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
                dz = torch.ops.aten.tanh_backward(torch.mm(dz, self.layers[i].weight), h_in)


class TensorActor:
    """A TorchRL probabilistic actor run on plain tensors, with its own modules and distribution class.

    ``ProbabilisticActor(TensorDictModule(net, in_keys=[obs], out_keys=params), distribution_class, kwargs)`` is
    ``dist = distribution_class(**params(net(obs)), **kwargs)``; this class calls exactly that, without building a
    TensorDict, so that a per-step policy call or a per-minibatch loss costs only the network and the
    distribution. The parameters are the actor's (shared, not copied).

    For TorchRL's :class:`~torchrl.modules.TanhNormal` (the continuous actor of
    :func:`~torchrl_irl.networks.make_actor`) two hot paths skip the distribution object:

    * :meth:`sample` draws ``affine(safe_tanh(torch.normal(loc, scale)))`` -- the very calls
      ``TanhNormal.sample`` makes, so the actions are bitwise those of the distribution for the same generator
      state (tested);
    * :meth:`log_prob_fn` inverts the tanh once per batch (actions are data: no gradient flows through them) and
      returns ``log π(a|s) = Σ log N(u; loc, scale) − C(a)``, with ``u = atanh(...)`` and the Jacobian term ``C``
      computed once by ``TanhNormal`` itself; per minibatch only the Gaussian term is evaluated.

    Other distributions (categorical, ...) go through the distribution object.

    Args:
        actor: a two-module probabilistic actor as built by :func:`torchrl_irl.networks.make_actor`.

    Raises:
        TypeError: for an actor of another structure (use TorchRL's ``Collector`` and ``ClipPPOLoss`` paths).
    """

    def __init__(self, actor: ProbabilisticTensorDictSequential) -> None:
        from torchrl.modules import TanhNormal

        modules = getattr(actor, "module", None)
        ok = isinstance(actor, ProbabilisticTensorDictSequential) and modules is not None and len(modules) == 2
        if ok:
            params, prob = modules[0], modules[-1]
            ok = isinstance(params, TensorDictModule) and len(params.in_keys) == 1 and hasattr(prob, "dist_keys")
        if not ok:
            raise TypeError(
                "TensorActor: expected ProbabilisticActor(TensorDictModule(net, in_keys=[observation], "
                f"out_keys=[...]), distribution_class=...) as make_actor builds, got {type(actor).__name__}. Use "
                "collector='torchrl' and ppo_fast_path=false for other actors."
            )
        self.actor = actor
        self.net = params.module
        self.in_key = params.in_keys[0]
        self.param_keys = list(params.out_keys)
        missing = [k for k in prob.in_keys if k not in self.param_keys]
        if missing:
            raise TypeError(f"TensorActor: the distribution reads {missing}, which the network does not write.")
        self._dist_args = [
            (dk[-1] if isinstance(dk, tuple) else dk, self.param_keys.index(ik))
            for dk, ik in zip(prob.dist_keys, prob.in_keys, strict=True)
        ]
        self.distribution_class = prob.distribution_class
        self.distribution_kwargs = dict(prob.distribution_kwargs)
        self.log_prob_key = getattr(prob, "log_prob_key", "action_log_prob")
        self.action_key = prob.out_keys[0]
        names = [name for name, _ in self._dist_args]
        self.tanh_normal = (
            self.distribution_class is TanhNormal
            and sorted(names) == ["loc", "scale"]
            and set(self.distribution_kwargs) <= {"low", "high"}
        )
        if self.tanh_normal:
            low = torch.as_tensor(self.distribution_kwargs.get("low", -1.0))
            high = torch.as_tensor(self.distribution_kwargs.get("high", 1.0))
            self._affine = bool((high != 1.0).any() or (low != -1.0).any())
            self._affine_loc, self._affine_scale = (high + low) / 2, (high - low) / 2
        self._plain = self._plain_head()

    def gaussian_head_unsupported(self) -> str | None:
        """Why the actor is not a TanhNormal over ``(loc, scale)`` from ``Sequential(MLP,
        AddStateIndependentNormalScale(scale_mapping="exp"))`` (``None`` if it is): the structure that the plain-tensor
        sampling here, the written-out PPO gradients and the closed-form Fisher products assume."""
        net = self.net
        if not self.tanh_normal or self._dist_args != [("loc", 0), ("scale", 1)]:
            return "the actor is not a TanhNormal over (loc, scale)"
        if not (isinstance(net, nn.Sequential) and len(net) == 2):
            return "the actor network is not Sequential(MLP, AddStateIndependentNormalScale)"
        head = net[1]
        if type(head).__name__ != "AddStateIndependentNormalScale" or head.scale_mapping != "exp":
            return "the actor's scale is not AddStateIndependentNormalScale(scale_mapping='exp')"
        return None

    def _plain_head(self) -> tuple[TanhMLP, nn.Module] | None:
        """``(mlp, scale head)`` when the network is ``Sequential(tanh MLP, AddStateIndependentNormalScale)``, as
        ``make_actor(..., activation="tanh", state_dependent_scale=False)`` builds: :meth:`sample` then calls the
        layers directly (the same ops as the modules, without their ``__call__`` overhead)."""
        if self.gaussian_head_unsupported() is not None:
            return None
        net = self.net
        head = net[1]
        if head._forward_hooks or head._forward_pre_hooks or net._forward_hooks or net._forward_pre_hooks:
            return None
        return (TanhMLP(net[0]), head) if TanhMLP.unsupported(net[0]) is None else None

    def params(self, observation: torch.Tensor) -> dict[str, torch.Tensor]:
        """The distribution's keyword arguments (e.g. ``loc``, ``scale``) at ``observation``, with autograd."""
        out = self.net(observation)
        if isinstance(out, torch.Tensor):
            out = (out,)
        return {name: out[i] for name, i in self._dist_args}

    def dist_from(self, params: dict[str, torch.Tensor]) -> D.Distribution:
        return self.distribution_class(**params, **self.distribution_kwargs)

    def dist(self, observation: torch.Tensor) -> D.Distribution:
        """The policy's distribution at ``observation`` (the actor's ``in_key`` value), with autograd."""
        return self.dist_from(self.params(observation))

    @torch.no_grad()
    def sample(self, observation: torch.Tensor) -> tuple[torch.Tensor, dict[str, torch.Tensor]]:
        """A random action at ``observation`` and the distribution parameters it was drawn from."""
        if self._plain is not None:  # AddStateIndependentNormalScale.forward: exp of the expanded log-std, clamped
            mlp, head = self._plain
            loc = mlp.output(observation)
            scale = head.state_independent_scale.expand_as(loc).exp().clamp_min(head.scale_lb)
            params = {"loc": loc, "scale": scale}
        else:
            params = self.params(observation)
        if not self.tanh_normal:
            return self.dist_from(params).sample(), params
        # TanhNormal.sample: Normal.sample (torch.normal), SafeTanhTransform (tanh clamped to 1 - resolution),
        # then the affine map to [low, high] when the bounds are not [-1, 1].
        u = torch.normal(params["loc"], params["scale"])
        lim = 1.0 - torch.finfo(u.dtype).resolution
        x = u.tanh().clamp(-lim, lim)
        if self._affine:
            x = self._affine_loc + self._affine_scale * x
        return x, params

    @torch.no_grad()
    def prepare_log_prob(self, action: torch.Tensor) -> dict[str, torch.Tensor]:
        """Per-batch constants of ``log π(action | ·)``: for a TanhNormal the inverse tanh ``u`` and the Jacobian term.

        Actions are data (no gradient flows through them), so ``u = atanh(...)`` and
        ``C(a) = log N(u; 0, 1) − log π(a | loc=0, scale=1)`` (the tanh/affine log-det-Jacobian, computed by
        ``TanhNormal`` itself) are computed once for all rows.
        """
        if not self.tanh_normal:
            return {"action": action}
        zeros = torch.zeros_like(action)
        ref = self.dist_from({"loc": zeros, "scale": torch.ones_like(action)})
        u = action
        for transform in reversed(ref.transforms):
            u = transform.inv(u)
        jacobian = D.Normal(zeros, 1.0).log_prob(u).sum(-1) - ref.log_prob(action)
        return {"u": u, "jacobian": jacobian}

    def log_prob(self, observation: torch.Tensor, prepared: dict[str, torch.Tensor]) -> torch.Tensor:
        """``log π(a|s)`` from :meth:`prepare_log_prob`'s rows (indexed like ``observation``), with autograd."""
        if not self.tanh_normal:
            return self.dist(observation).log_prob(prepared["action"])
        p = self.params(observation)
        loc, scale = p["loc"], p["scale"]
        # torch.distributions.Normal.log_prob, term by term, summed over the action dimensions.
        normal = -((prepared["u"] - loc) ** 2) / (2 * scale**2) - scale.log() - math.log(math.sqrt(2 * math.pi))
        return normal.sum(-1) - prepared["jacobian"]

    def log_prob_fn(self, action: torch.Tensor) -> Callable[[torch.Tensor, torch.Tensor | None], torch.Tensor]:
        """``f(observation, index) -> log π(action[index] | observation)``, differentiable in the parameters."""
        prepared = self.prepare_log_prob(action)

        def log_prob(obs: torch.Tensor, idx: torch.Tensor | None) -> torch.Tensor:
            rows = prepared if idx is None else {k: v[idx] for k, v in prepared.items()}
            return self.log_prob(obs, rows)

        return log_prob
