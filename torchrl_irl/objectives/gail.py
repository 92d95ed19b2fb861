"""GAIL's discriminator loss as a TorchRL :class:`~torchrl.objectives.LossModule`, working on logits.

Also home of the machinery shared with :mod:`torchrl_irl.objectives.airl`: uniform sampling of the expert and
agent sides (:func:`sample_uniform`), the class-balanced logistic loss, the gradient penalty, the entropy
bonus and the diagnostics.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass
from typing import Literal

import torch
import torch.nn.functional as F
from tensordict import TensorDict, TensorDictBase, TensorDictParams
from tensordict.nn import TensorDictModule, TensorDictModuleBase
from tensordict.utils import NestedKey, unravel_key
from torchrl.objectives import LossModule

from torchrl_irl.rewards.networks import LOGITS_KEY
from torchrl_irl.torchrl_compat import reduce_loss

logger = logging.getLogger(__name__)

__all__ = ["GAILDiscriminatorLoss", "binary_entropy_from_logits", "sample_uniform"]


def sample_uniform(
    tensordict: TensorDictBase,
    batch_size: int | None,
    *,
    generator: torch.Generator | None = None,
    replacement: bool = False,
    name: str = "batch",
) -> TensorDictBase:
    """Flatten ``tensordict`` to one batch dimension and draw ``batch_size`` rows uniformly at random.

    Every row has the same probability of being drawn (not the first ``batch_size`` rows, TorchRL's GAIL
    recipe's shortcut); without replacement no row appears twice in a draw.

    Args:
        tensordict: the data, of any batch shape (flattened first).
        batch_size: rows to draw; ``None`` returns all rows (flattened), in order.

    Keyword Args:
        generator: the random source (``None``: torch's global generator). Checkpoint
            ``generator.get_state()`` to resume a run exactly.
        replacement: draw with replacement (then ``batch_size`` may exceed the number of rows).
        name: what the data is, for error messages (``"expert"``, ``"agent"``).

    Raises:
        ValueError: if the data is empty, or holds fewer rows than ``batch_size`` without replacement.

    Examples:
        >>> from tensordict import TensorDict
        >>> td = TensorDict({"x": torch.arange(10)}, [10])
        >>> sample_uniform(td, 4, generator=torch.Generator().manual_seed(0)).shape
        torch.Size([4])
    """
    flat = tensordict.reshape(-1)
    n = flat.batch_size[0]
    if n == 0:
        raise ValueError(f"{name}: the batch is empty (batch size {tuple(tensordict.batch_size)}); nothing to sample.")
    if batch_size is None:
        return flat
    if batch_size < 1:
        raise ValueError(f"{name}_batch_size: expected >= 1 or None, got {batch_size}.")
    rng_device = generator.device if generator is not None else torch.device("cpu")
    if replacement:
        idx = torch.randint(n, (batch_size,), generator=generator, device=rng_device)
    else:
        if batch_size > n:
            raise ValueError(
                f"{name}_batch_size: asked for {batch_size} samples without replacement but the {name} batch holds "
                f"only {n} transitions. Lower {name}_batch_size to <= {n}, provide more data, or sample with "
                "replacement."
            )
        idx = torch.randperm(n, generator=generator, device=rng_device)[:batch_size]
    return flat[idx.to(flat.device)] if flat.device is not None else flat[idx]


def binary_entropy_from_logits(logits: torch.Tensor) -> torch.Tensor:
    """Entropy ``H(D) = −D log D − (1−D) log(1−D)`` of ``D = sigmoid(logits)``, computed from the logits.

    ``H = σ(l)·softplus(−l) + σ(−l)·softplus(l)``: finite, with finite gradients, for any logit.
    """
    return torch.sigmoid(logits) * F.softplus(-logits) + torch.sigmoid(-logits) * F.softplus(logits)


def _prefixed(prefix: NestedKey, key: NestedKey) -> tuple[str, ...]:
    p = (prefix,) if isinstance(prefix, str) else tuple(prefix)
    k = (key,) if isinstance(key, str) else tuple(key)
    return (*p, *k)


class AdversarialDiscriminatorLoss(LossModule):
    """Shared body of the GAIL and AIRL discriminator losses (not public: subclass one of those).

    Why 11 parameters: TorchRL's convention for a loss, every option a keyword argument of the constructor (configs mirror them).

    A subclass provides the network (``_network_name``), the keys its logit needs (``_input_keys``), the logit
    itself (``_logits``) and the output the gradient penalty differentiates (``_penalised_output``).
    """

    _network_name: str

    def __init__(
        self,
        network: TensorDictModuleBase,
        *,
        network_fix: str,
        expert_batch_size: int | None,
        agent_batch_size: int | None,
        sample_with_replacement: bool,
        gradient_penalty_coeff: float,
        entropy_coeff: float,
        generator: torch.Generator | None,
        reduction: Literal["none", "mean", "sum"],
        penalty_skip_key: NestedKey | None = None,
        penalty_indicator_key: NestedKey | None = None,
    ) -> None:
        super().__init__()
        if not isinstance(network, TensorDictModuleBase):
            raise TypeError(
                f"{self._network_name}: expected a TensorDictModule, got {type(network).__name__}. {network_fix}"
            )
        if reduction not in ("none", "mean", "sum"):
            raise ValueError(f"reduction: expected 'none', 'mean' or 'sum', got {reduction!r}.")
        for name, value in (("expert_batch_size", expert_batch_size), ("agent_batch_size", agent_batch_size)):
            if value is not None and (not isinstance(value, int) or value < 1):
                raise ValueError(f"{name}: expected a positive int or None (use the whole batch), got {value!r}.")
        if gradient_penalty_coeff < 0:
            raise ValueError(f"gradient_penalty_coeff: expected >= 0 (0 disables it), got {gradient_penalty_coeff}.")
        if entropy_coeff < 0:
            raise ValueError(f"entropy_coeff: expected >= 0 (0 disables it), got {entropy_coeff}.")
        if generator is not None and not isinstance(generator, torch.Generator):
            raise TypeError(f"generator: expected a torch.Generator or None, got {type(generator).__name__}.")
        self.expert_batch_size = expert_batch_size
        self.agent_batch_size = agent_batch_size
        self.sample_with_replacement = bool(sample_with_replacement)
        self.gradient_penalty_coeff = float(gradient_penalty_coeff)
        self.entropy_coeff = float(entropy_coeff)
        self.generator = generator
        self.reduction = reduction
        self.penalty_skip_key = penalty_skip_key
        self.penalty_indicator_key = penalty_indicator_key
        self.convert_to_functional(network, self._network_name)

    # ----------------------------------------------------------------- subclass hooks
    def _input_keys(self) -> list[NestedKey]:
        raise NotImplementedError

    def _logits(self, inputs: TensorDictBase, n_expert: int) -> tuple[torch.Tensor, dict[str, torch.Tensor]]:
        """Flat logits ``[N]`` (high = expert) of the concatenated batch, and extra diagnostics."""
        raise NotImplementedError

    def _penalised_output(self, inputs: TensorDictBase) -> torch.Tensor:
        raise NotImplementedError

    # ----------------------------------------------------------------- TorchRL plumbing
    def _forward_value_estimator_keys(self, **kwargs) -> None:  # no value estimator
        pass

    @property
    def in_keys(self) -> list[NestedKey]:
        keys = self._input_keys()
        return [_prefixed(group, k) for group in (self.tensor_keys.expert, self.tensor_keys.agent) for k in keys]

    @property
    def out_keys(self) -> list[str]:
        keys = ["loss_discriminator"]
        if self.gradient_penalty_coeff > 0:
            keys.append("loss_gradient_penalty")
        if self.entropy_coeff > 0:
            keys.append("loss_entropy")
        keys += [
            "expert_accuracy",
            "agent_accuracy",
            "discriminator_entropy",
            "expert_logit_mean",
            "agent_logit_mean",
        ]
        if self.gradient_penalty_coeff > 0:
            keys.append("gradient_norm")
        return keys

    def _run(self, inputs: TensorDictBase) -> TensorDictBase:
        """Run the trained network (functional parameters) on a shallow copy of ``inputs``."""
        net = getattr(self, self._network_name)
        params = getattr(self, self._network_name + "_params")
        with params.to_module(net):
            return net(inputs.copy())

    def _read(self, out: TensorDictBase, key: NestedKey, what: str) -> torch.Tensor:
        value = out.get(key, None)
        if value is None:
            written = list(getattr(getattr(self, self._network_name), "out_keys", []))
            raise KeyError(
                f"{type(self).__name__}: the loss reads the {what} under {key!r}, but the {self._network_name} "
                f"writes {written}. Build the network with out_key={key!r} or point the loss at one of its outputs "
                f"with loss.set_keys({what}=<key>)."
            )
        return value

    # ----------------------------------------------------------------- data
    def _side(self, tensordict: TensorDictBase, which: Literal["expert", "agent"]) -> TensorDictBase:
        group = getattr(self.tensor_keys, which)
        data = tensordict.get(group, None)
        if not isinstance(data, TensorDictBase):
            raise KeyError(
                f"{type(self).__name__}: expected the {which} transitions as a sub-TensorDict under {group!r}, "
                f"found {type(data).__name__ if data is not None else 'nothing'} (top-level keys: "
                f"{list(tensordict.keys())}). Call loss(TensorDict(expert=expert_td, agent=agent_td)) or rename "
                f"the group with loss.set_keys({which}=...)."
            )
        keys = self._input_keys()
        if self.penalty_skip_key is not None and self.penalty_skip_key not in keys:
            keys = [*keys, self.penalty_skip_key]
        missing = [k for k in keys if k not in data.keys(True)]
        if missing:
            raise KeyError(
                f"{type(self).__name__}: the {which} transitions (under {group!r}) lack {missing}; the loss reads "
                f"{keys} from each side. Expert demos and agent batches must carry the same keys (normalise both "
                "with the same ObsNormStats), or rebuild the networks with the keys your data has."
            )
        mask = data.get(self.tensor_keys.mask, None)
        # Data are constants here: no gradient flows back into whatever produced them (e.g. actions still
        # attached to the policy's graph after env.rollout(policy) outside no_grad).
        data = data.select(*keys).detach()
        if mask is not None:  # padded trajectories (split_trajs): only valid steps are samples
            data = data[mask.reshape(data.batch_size).bool()]
        batch_size = self.expert_batch_size if which == "expert" else self.agent_batch_size
        return sample_uniform(
            data, batch_size, generator=self.generator, replacement=self.sample_with_replacement, name=which
        )

    @staticmethod
    def _check_compatible(expert: TensorDictBase, agent: TensorDictBase) -> None:
        for key in expert.keys(True, True):
            e, a = expert.get(key), agent.get(key)
            if e.shape[1:] != a.shape[1:] or e.dtype != a.dtype:
                raise ValueError(
                    f"key {key!r}: expert data has per-sample shape {tuple(e.shape[1:])} and dtype {e.dtype}, agent "
                    f"data {tuple(a.shape[1:])} and {a.dtype}; they must match. Validate the demos against the env "
                    "(torchrl_irl.data.validate_demos) and cast them to the env's dtypes."
                )

    def _gradient_penalty(self, expert: TensorDictBase, agent: TensorDictBase) -> tuple[torch.Tensor, torch.Tensor]:
        """WGAN-GP (Gulrajani et al., 2017, arXiv:1704.00028): ``(‖∇_x̂ D(x̂)‖ − 1)²`` at mixed inputs.

        With ``penalty_skip_key`` (DAC's absorbing flag) the flagged rows stay out of the pairs, and with
        ``penalty_indicator_key`` the last feature of that key (the absorbing indicator) out of the gradient norm:
        the penalty is a smoothness prior over real states and actions. The absorbing state is a discrete extra
        state, not a point on a line between two of them, so its price is left to the data (how often each side
        terminates) rather than tied, one unit of slope per unit of distance, to the expert's real states.
        """
        if self.penalty_skip_key is not None:
            keep_e = ~expert.get(self.penalty_skip_key).reshape(-1)
            keep_a = ~agent.get(self.penalty_skip_key).reshape(-1)
            if not (keep_e.all() and keep_a.all()):  # nothing to drop: the same draws as without the key
                expert, agent = expert[keep_e], agent[keep_a]
                if not (len(expert) and len(agent)):
                    zero = next(self.parameters()).new_zeros(1)
                    return zero, zero
        n_e, n_a = expert.batch_size[0], agent.batch_size[0]
        n = min(n_e, n_a)
        g, dev = self.generator, (self.generator.device if self.generator is not None else torch.device("cpu"))
        # Pair rows uniformly when the sides differ in size (never the first n rows of the larger side).
        ie = torch.randperm(n_e, generator=g, device=dev)[:n] if n_e > n else torch.arange(n)
        ia = torch.randperm(n_a, generator=g, device=dev)[:n] if n_a > n else torch.arange(n)
        alpha = torch.rand(n, generator=g, device=dev)
        e, a = expert[ie.to(expert.device or "cpu")], agent[ia.to(agent.device or "cpu")]
        mixed = e.clone(False)
        leaves, indicator = [], []
        for key in e.keys(True, True):
            xe = e.get(key)
            if not xe.is_floating_point():  # flags, integer actions: taken from the expert side
                continue
            w = alpha.to(xe).reshape(n, *([1] * (xe.ndim - 1)))
            x = (w * xe + (1 - w) * a.get(key)).detach().requires_grad_(True)
            mixed.set(key, x)
            leaves.append(x)
            indicator.append(
                self.penalty_indicator_key is not None and unravel_key(key) == unravel_key(self.penalty_indicator_key)
            )
        out = self._penalised_output(mixed)
        grads = torch.autograd.grad(out.sum(), leaves, create_graph=True, allow_unused=True)
        flat = [
            (gr[..., :-1] if ind else gr).reshape(n, -1)
            for gr, ind in zip(grads, indicator, strict=True)
            if gr is not None
        ]
        if not flat:
            raise ValueError(
                f"{type(self).__name__}: the gradient penalty found no floating-point input the network depends on."
            )
        norm = torch.linalg.vector_norm(torch.cat(flat, -1), dim=-1)
        return (norm - 1).pow(2), norm

    # ----------------------------------------------------------------- loss
    def forward(self, tensordict: TensorDictBase) -> TensorDict:
        expert = self._side(tensordict, "expert")
        agent = self._side(tensordict, "agent")
        self._check_compatible(expert, agent)
        n_e, n_a = expert.batch_size[0], agent.batch_size[0]
        inputs = torch.cat([expert, agent], 0)
        logits, extra = self._logits(inputs, n_e)
        if logits.shape != (n_e + n_a,):
            raise ValueError(
                f"{type(self).__name__}: expected one logit per transition ({n_e + n_a}), got shape "
                f"{tuple(logits.shape)}. The network must write a [*batch, 1] (or [*batch]) output."
            )
        labels = torch.cat([logits.new_ones(n_e), logits.new_zeros(n_a)])
        # Class-balanced: each side weighs half, whatever the sizes; with equal sizes this is plain BCE.
        total = n_e + n_a
        weight = torch.cat([logits.new_full((n_e,), total / (2 * n_e)), logits.new_full((n_a,), total / (2 * n_a))])
        per_sample = F.binary_cross_entropy_with_logits(logits, labels, weight=weight, reduction="none")
        out: dict[str, torch.Tensor] = {"loss_discriminator": reduce_loss(per_sample, self.reduction)}
        entropy = binary_entropy_from_logits(logits)
        if self.gradient_penalty_coeff > 0:
            penalty, grad_norm = self._gradient_penalty(expert, agent)
            out["loss_gradient_penalty"] = self.gradient_penalty_coeff * reduce_loss(penalty, self.reduction)
            out["gradient_norm"] = grad_norm.detach().mean()
        if self.entropy_coeff > 0:
            out["loss_entropy"] = -self.entropy_coeff * reduce_loss(weight * entropy, self.reduction)
        logits_e, logits_a = logits.detach().split([n_e, n_a])
        entropy = entropy.detach()
        out["expert_accuracy"] = (logits_e > 0).float().mean()
        out["agent_accuracy"] = (logits_a < 0).float().mean()
        out["discriminator_entropy"] = 0.5 * (entropy[:n_e].mean() + entropy[n_e:].mean())
        out["expert_logit_mean"] = logits_e.mean()
        out["agent_logit_mean"] = logits_a.mean()
        out.update({k: v.detach() for k, v in extra.items()})
        return TensorDict(out, batch_size=[])


class GAILDiscriminatorLoss(AdversarialDiscriminatorLoss):
    r"""GAIL's discriminator loss on logits: expert transitions labelled 1, agent transitions 0.

    Ho & Ermon (2016), "Generative Adversarial Imitation Learning", arXiv:1606.03476. With the discriminator's
    logit ``l = logit D(x)`` (``D`` = probability that ``x`` comes from the expert, so high = expert)::

        loss_discriminator = ½ E_expert[−log D] + ½ E_agent[−log(1 − D)]
                           = ½ E_expert[softplus(−l)] + ½ E_agent[softplus(l)]

    computed with ``binary_cross_entropy_with_logits`` (class-balanced weights, so unequal expert and agent
    batch sizes still weigh each side half). Optional terms:

    * gradient penalty (Gulrajani et al., 2017, arXiv:1704.00028): ``λ·E[(‖∇_x̂ l(x̂)‖₂ − 1)²]`` at
      ``x̂ = α·x_expert + (1 − α)·x_agent`` with one ``α ~ U(0, 1)`` per pair (floating-point inputs only;
      flags and integer actions are taken from the expert row);
    * entropy bonus (as in the original GAIL code): ``loss_entropy = −c·E[H(D)]``.

    Sign convention: ``D`` is the probability of *expert* (as in imitation); the paper's discriminator is
    high on the policy, ``D_paper = 1 − D``, so its policy cost ``log D_paper`` is ``log(1 − D)``.

    The policy's reward is computed from the same logit by
    :class:`~torchrl_irl.rewards.transform.LearnedReward` (``−log(1 − D) = softplus(l)`` or ``log D``).

    How this differs from TorchRL's :class:`~torchrl.objectives.GAILLoss`: TorchRL's loss stores *sigmoid
    probabilities* under the key ``d_logits`` and applies ``BCELoss`` to them (saturating: ``log 0`` once
    ``D`` rounds to 0 or 1), needs expert and collector data of the *same* size side by side in one
    TensorDict under different key names, and has no reward side. Here the network writes true logits, the
    expert and agent sides are separate sub-TensorDicts of any sizes (sampled uniformly on request), and the
    reward transform shares the key and sign convention.

    Args:
        discriminator_network: a module reading a transition and writing its logit under
            ``logits_expert_is_high`` (see :func:`~torchrl_irl.rewards.networks.make_discriminator`).

    Keyword Args:
        expert_batch_size: expert transitions drawn uniformly per call; ``None`` uses them all.
        agent_batch_size: agent transitions drawn uniformly per call; ``None`` uses them all.
        sample_with_replacement: draw with replacement (default: without, and asking for more rows than there
            are raises).
        gradient_penalty_coeff: ``λ`` of the gradient penalty; 0 (default) disables it.
        entropy_coeff: ``c`` of the entropy bonus; 0 (default) disables it.
        generator: random source for sampling and interpolation coefficients (checkpoint its state to resume
            exactly); ``None`` uses torch's global generator.
        reduction: ``"mean"`` (default), ``"sum"`` or ``"none"``. ``"none"`` returns ``loss_discriminator`` and
            ``loss_entropy`` per transition, shape ``[N_expert + N_agent]`` (expert rows first, flattened, after
            sampling), whose mean is the ``"mean"`` value; ``loss_gradient_penalty`` per pair,
            ``[min(N_expert, N_agent)]``.
        penalty_skip_key: a boolean row flag (DAC's ``"absorbing"``): flagged rows are left out of the gradient
            penalty's pairs. ``None`` (default): every row is paired.
        penalty_indicator_key: an input key whose last feature is the absorbing indicator (DAC's
            ``"observation_dac"``): that feature is left out of the penalised gradient norm.

    Keys read (rename with :meth:`set_keys`): the groups ``expert`` and ``agent`` (sub-TensorDicts of any batch
    shapes, flattened), inside each the discriminator's ``in_keys`` and, if present, the padding mask
    ``("collector", "mask")``; ``logits`` (default ``"logits_expert_is_high"``) from the discriminator's output.
    Nothing else is read: in particular never ``("next", "reward")``. The input is not modified.

    Returns a TensorDict with ``loss_discriminator`` (+ ``loss_gradient_penalty``, ``loss_entropy`` when
    enabled) and detached diagnostics ``expert_accuracy`` (fraction of expert logits > 0), ``agent_accuracy``
    (fraction of agent logits < 0), ``discriminator_entropy``, ``expert_logit_mean``, ``agent_logit_mean``
    (+ ``gradient_norm``).

    Examples:
        >>> import torch
        >>> from tensordict import TensorDict
        >>> from torchrl_irl.rewards.networks import make_discriminator
        >>> disc = make_discriminator(3, 1, hidden_sizes=(16,))
        >>> loss = GAILDiscriminatorLoss(disc, expert_batch_size=8, agent_batch_size=8, gradient_penalty_coeff=1.0)
        >>> expert = TensorDict({"observation": torch.randn(100, 3), "action": torch.rand(100, 1)}, [100])
        >>> agent = TensorDict({"observation": torch.randn(4, 16, 3), "action": torch.rand(4, 16, 1)}, [4, 16])
        >>> out = loss(TensorDict(expert=expert, agent=agent))
        >>> (out["loss_discriminator"] + out["loss_gradient_penalty"]).backward()
        >>> sorted(k for k in out.keys() if k.startswith("loss_"))
        ['loss_discriminator', 'loss_gradient_penalty']
    """

    @dataclass
    class _AcceptedKeys:
        """Keys read by the loss.

        Attributes:
            expert: the group holding the expert transitions. Defaults to ``"expert"``.
            agent: the group holding the agent transitions. Defaults to ``"agent"``.
            logits: the discriminator's output, the logit of P(expert). Defaults to ``"logits_expert_is_high"``.
            mask: optional validity mask inside each group (padded trajectories). Defaults to
                ``("collector", "mask")``.
        """

        expert: NestedKey = "expert"
        agent: NestedKey = "agent"
        logits: NestedKey = LOGITS_KEY
        mask: NestedKey = ("collector", "mask")

    default_keys = _AcceptedKeys
    tensor_keys: _AcceptedKeys
    _network_name = "discriminator_network"
    discriminator_network: TensorDictModule
    discriminator_network_params: TensorDictParams
    target_discriminator_network_params: TensorDictParams

    def __init__(
        self,
        discriminator_network: TensorDictModuleBase,
        *,
        expert_batch_size: int | None = None,
        agent_batch_size: int | None = None,
        sample_with_replacement: bool = False,
        gradient_penalty_coeff: float = 0.0,
        entropy_coeff: float = 0.0,
        generator: torch.Generator | None = None,
        reduction: Literal["none", "mean", "sum"] = "mean",
        penalty_skip_key: NestedKey | None = None,
        penalty_indicator_key: NestedKey | None = None,
    ) -> None:
        super().__init__(
            discriminator_network,
            network_fix="Wrap an nn.Module writing the logits with TensorDictModule(net, in_keys=..., "
            "out_keys=['logits_expert_is_high']) or use torchrl_irl.rewards.networks.make_discriminator.",
            expert_batch_size=expert_batch_size,
            agent_batch_size=agent_batch_size,
            sample_with_replacement=sample_with_replacement,
            gradient_penalty_coeff=gradient_penalty_coeff,
            entropy_coeff=entropy_coeff,
            generator=generator,
            reduction=reduction,
            penalty_skip_key=penalty_skip_key,
            penalty_indicator_key=penalty_indicator_key,
        )

    def _input_keys(self) -> list[NestedKey]:
        return list(self.discriminator_network.in_keys)

    def _logits(self, inputs: TensorDictBase, n_expert: int) -> tuple[torch.Tensor, dict[str, torch.Tensor]]:
        logits = self._read(self._run(inputs), self.tensor_keys.logits, "logits")
        return logits.reshape(inputs.batch_size[0], -1).squeeze(-1), {}

    def _penalised_output(self, inputs: TensorDictBase) -> torch.Tensor:
        return self._read(self._run(inputs), self.tensor_keys.logits, "logits")
