"""Discriminator and reward networks for adversarial imitation, as TensorDict modules.

Two builders, both reading a TED TensorDict (``observation``, ``action``, ``("next", "observation")``,
``("next", "terminated")``) and writing one ``[*batch, 1]`` output:

* :func:`make_discriminator`: an MLP classifier for GAIL (Ho & Ermon, 2016, arXiv:1606.03476) writing
  ``logits_expert_is_high`` -- the logit of ``D = P(expert | input)``: high means "looks like the expert".
* :class:`AIRLRewardNet`: AIRL's shaped reward (Fu, Luo & Levine, 2018, arXiv:1710.11248)
  ``f(s, a, s') = g(s[, a]) + γ·(1 − terminated)·h(s') − h(s)``, with the unshaped ``g`` exposed on its own
  (:attr:`AIRLRewardNet.g`) for evaluation and reward transfer.

Both are ordinary :class:`~tensordict.nn.TensorDictModuleBase` instances: the losses in
:mod:`torchrl_irl.objectives` train them, :class:`~torchrl_irl.rewards.transform.LearnedReward` turns their
output into ``("next", "reward")``.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Literal

import torch
import torch.nn.functional as F
from tensordict import TensorDictBase
from tensordict.nn import TensorDictModule, TensorDictModuleBase
from tensordict.utils import NestedKey
from torch import nn
from torchrl.modules import MLP

__all__ = [
    "LOGITS_KEY",
    "AIRLRewardNet",
    "ConcatMLP",
    "make_discriminator",
]

#: Default key of a discriminator's output: the logit of P(expert | input). High = expert.
LOGITS_KEY = "logits_expert_is_high"

_ACTIVATIONS = {"relu": nn.ReLU, "tanh": nn.Tanh, "elu": nn.ELU, "silu": nn.SiLU}


def activation_class(name: str) -> type[nn.Module]:
    if name not in _ACTIVATIONS:
        raise ValueError(f"activation: expected one of {sorted(_ACTIVATIONS)}, got {name!r}.")
    return _ACTIVATIONS[name]


def _next_key(key: NestedKey) -> tuple[str, ...]:
    return ("next", *((key,) if isinstance(key, str) else tuple(key)))


class ConcatMLP(nn.Module):
    """An MLP over the concatenation of several inputs, with a scalar output ``[*batch, 1]``.

    Inputs are cast to float; an input declared as a discrete index (``num_classes[i]`` set) is one-hot encoded
    first, so one network handles continuous, one-hot and integer-index actions.

    Args:
        in_dims: feature size of each input (for an index input: its number of classes).

    Keyword Args:
        num_classes: per input, the number of classes if that input is an integer index, else ``None``.
        hidden_sizes: hidden layer widths.
        activation: ``"relu" | "tanh" | "elu" | "silu"``.

    Examples:
        >>> net = ConcatMLP([3, 1], hidden_sizes=(16,))
        >>> net(torch.randn(5, 3), torch.randn(5, 1)).shape
        torch.Size([5, 1])
    """

    def __init__(
        self,
        in_dims: Sequence[int],
        *,
        num_classes: Sequence[int | None] | None = None,
        hidden_sizes: Sequence[int] = (64, 64),
        activation: Literal["relu", "tanh", "elu", "silu"] = "tanh",
    ) -> None:
        super().__init__()
        self.num_classes = list(num_classes) if num_classes is not None else [None] * len(in_dims)
        if len(self.num_classes) != len(in_dims):
            raise ValueError(
                f"num_classes: expected one entry per input ({len(in_dims)}), got {len(self.num_classes)}."
            )
        self.mlp = MLP(
            in_features=int(sum(in_dims)),
            out_features=1,
            num_cells=list(hidden_sizes),
            activation_class=activation_class(activation),
        )

    def forward(self, *inputs: torch.Tensor) -> torch.Tensor:
        # The first input (an observation) fixes the batch rank: [*batch, features].
        batch_ndim = inputs[0].ndim - 1
        dtype = next(self.mlp.parameters()).dtype
        parts = []
        for x, n in zip(inputs, self.num_classes, strict=True):
            if n is not None:
                idx = x.long()
                if idx.ndim == batch_ndim + 1:  # [*batch, 1] index
                    idx = idx.squeeze(-1)
                x = F.one_hot(idx, n)
            parts.append(x.to(dtype))
        return self.mlp(torch.cat(parts, -1))


def make_discriminator(
    observation_dim: int,
    action_dim: int | None = None,
    *,
    inputs: Literal["state_action", "state", "state_next_state"] = "state_action",
    num_discrete_actions: int | None = None,
    hidden_sizes: Sequence[int] = (64, 64),
    activation: Literal["relu", "tanh", "elu", "silu"] = "tanh",
    observation_key: NestedKey = "observation",
    action_key: NestedKey = "action",
    next_observation_key: NestedKey | None = None,
    out_key: NestedKey = LOGITS_KEY,
) -> TensorDictModule:
    """A GAIL discriminator: an MLP writing the logit of ``D = P(expert | input)`` (high = expert).

    GAIL (Ho & Ermon, 2016, arXiv:1606.03476) trains ``D(s, a)``; state-only variants (``D(s)``, ``D(s, s')``)
    imitate from observations alone. The network outputs a *logit* ``l``, never a probability, so that
    ``log D = logsigmoid(l)`` and ``log(1 − D) = logsigmoid(−l)`` stay finite for any ``l``.

    Args:
        observation_dim: size of the observation vector.
        action_dim: size of the action vector (continuous or one-hot); for integer-index actions pass
            ``num_discrete_actions`` instead. Required when ``inputs="state_action"``.

    Keyword Args:
        inputs: ``"state_action"`` (``D(s, a)``), ``"state"`` (``D(s)``) or ``"state_next_state"``
            (``D(s, s')``).
        num_discrete_actions: number of actions when ``action`` holds integer indices (one-hot encoded inside).
        hidden_sizes: hidden layer widths. Default ``(64, 64)``.
        activation: hidden activation. Default ``"tanh"``.
        observation_key: observation key read (e.g. ``"observation_norm"`` to share the env's frozen
            normalisation, the same statistics for expert and agent data).
        action_key: action key read.
        next_observation_key: next-observation key read; defaults to ``("next", observation_key)``.
        out_key: key written. Default ``"logits_expert_is_high"``.

    Returns:
        A :class:`~tensordict.nn.TensorDictModule` reading the keys above and writing ``out_key``
        (``[*batch, 1]``).

    Examples:
        >>> import torch
        >>> from tensordict import TensorDict
        >>> disc = make_discriminator(3, 1, hidden_sizes=(16,))
        >>> td = TensorDict({"observation": torch.randn(4, 3), "action": torch.randn(4, 1)}, [4])
        >>> disc(td)["logits_expert_is_high"].shape
        torch.Size([4, 1])
    """
    if next_observation_key is None:
        next_observation_key = _next_key(observation_key)
    if inputs == "state_action":
        if action_dim is None and num_discrete_actions is None:
            raise ValueError(
                "make_discriminator: inputs='state_action' needs action_dim (continuous or one-hot actions) or "
                "num_discrete_actions (integer-index actions), got neither. Pass one, or use inputs='state'."
            )
        if num_discrete_actions is not None:
            dims, classes = [observation_dim, num_discrete_actions], [None, num_discrete_actions]
        else:
            dims, classes = [observation_dim, action_dim], [None, None]
        in_keys = [observation_key, action_key]
    elif inputs == "state":
        dims, classes, in_keys = [observation_dim], [None], [observation_key]
    elif inputs == "state_next_state":
        dims, classes = [observation_dim, observation_dim], [None, None]
        in_keys = [observation_key, next_observation_key]
    else:
        raise ValueError(f"inputs: expected 'state_action', 'state' or 'state_next_state', got {inputs!r}.")
    net = ConcatMLP(dims, num_classes=classes, hidden_sizes=hidden_sizes, activation=activation)
    return TensorDictModule(net, in_keys=in_keys, out_keys=[out_key])


class AIRLRewardNet(TensorDictModuleBase):
    r"""AIRL's shaped reward ``f(s, a, s') = g(s[, a]) + γ·(1 − terminated)·h(s') − h(s)``.

    Why 16 parameters: a network's options are its constructor's keyword arguments, as TorchRL's modules take theirs.

    Fu, Luo & Levine (2018), "Learning Robust Rewards with Adversarial Inverse Reinforcement Learning",
    arXiv:1710.11248. ``g`` is the reward approximator, ``h`` a potential-based shaping term
    (Ng, Harada & Russell, 1999) that absorbs the dynamics-dependent part of the advantage; with a state-only
    ``g`` (``state_only=True``) the recovered reward is disentangled from the dynamics and transfers.

    The potential of the next state counts on every transition except a *termination*: on a time-limit
    truncation the episode would have gone on, so ``h(s')`` is kept. The termination flag is required -- there
    is no fallback to ``done``, which would zero ``h(s')`` on truncation.

    Keys read: ``observation_key``, ``action_key`` (unless ``state_only``), ``next_observation_key``,
    ``terminated_key``.

    Keys written (all ``[*batch, 1]``): ``out_key`` (``f``, default ``"reward_f"``), ``g_key`` (``g``, default
    ``"reward_g"``), ``potential_key`` (``h(s)``, default ``"potential"``) and ``next_potential_key``
    (``h(s')`` before masking, default ``("next", "potential")``).

    Args:
        observation_dim: size of the observation vector.
        action_dim: size of the action vector (continuous or one-hot); ignored when ``state_only``.

    Keyword Args:
        discount: the RL discount ``γ`` used by the policy optimiser (shaping is only policy-invariant with
            the same ``γ``).
        state_only: ``g(s)`` instead of ``g(s, a)`` (the transfer setting of the paper).
        num_discrete_actions: number of actions when ``action`` holds integer indices.
        g_hidden_sizes: hidden widths of ``g``. Default ``(64, 64)``.
        h_hidden_sizes: hidden widths of ``h``. Default ``(64, 64)``.
        activation: hidden activation of both. Default ``"tanh"``.
        observation_key, action_key, next_observation_key, terminated_key: keys read;
            ``next_observation_key`` defaults to ``("next", observation_key)``.
        out_key, g_key, potential_key, next_potential_key: keys written.

    Examples:
        >>> import torch
        >>> from tensordict import TensorDict
        >>> net = AIRLRewardNet(3, 1, discount=0.99, g_hidden_sizes=(16,), h_hidden_sizes=(16,))
        >>> td = TensorDict({
        ...     "observation": torch.randn(4, 3), "action": torch.randn(4, 1),
        ...     "next": {"observation": torch.randn(4, 3), "terminated": torch.zeros(4, 1, dtype=torch.bool)},
        ... }, [4])
        >>> net(td)["reward_f"].shape
        torch.Size([4, 1])
        >>> net.g(td)["reward_g"].shape  # the unshaped reward, for evaluation / transfer
        torch.Size([4, 1])
    """

    def __init__(
        self,
        observation_dim: int,
        action_dim: int | None = None,
        *,
        discount: float,
        state_only: bool = False,
        num_discrete_actions: int | None = None,
        g_hidden_sizes: Sequence[int] = (64, 64),
        h_hidden_sizes: Sequence[int] = (64, 64),
        activation: Literal["relu", "tanh", "elu", "silu"] = "tanh",
        observation_key: NestedKey = "observation",
        action_key: NestedKey = "action",
        next_observation_key: NestedKey | None = None,
        terminated_key: NestedKey = ("next", "terminated"),
        out_key: NestedKey = "reward_f",
        g_key: NestedKey = "reward_g",
        potential_key: NestedKey = "potential",
        next_potential_key: NestedKey = ("next", "potential"),
    ) -> None:
        super().__init__()
        if not 0.0 <= discount <= 1.0:
            raise ValueError(f"discount: expected 0 <= discount <= 1, got {discount}.")
        if next_observation_key is None:
            next_observation_key = _next_key(observation_key)
        self.discount = float(discount)
        self.state_only = bool(state_only)
        self.observation_key = observation_key
        self.next_observation_key = next_observation_key
        self.terminated_key = terminated_key
        self.out_key = out_key
        self.potential_key = potential_key
        self.next_potential_key = next_potential_key
        if state_only:
            g_in_keys, g_dims, g_classes = [observation_key], [observation_dim], [None]
        else:
            if action_dim is None and num_discrete_actions is None:
                raise ValueError(
                    "AIRLRewardNet: g(s, a) needs action_dim (continuous or one-hot actions) or "
                    "num_discrete_actions (integer-index actions), got neither. Pass one, or state_only=True."
                )
            g_in_keys = [observation_key, action_key]
            g_dims = [observation_dim, num_discrete_actions or action_dim]
            g_classes = [None, num_discrete_actions]
        #: ``g``: the unshaped reward (``reward_g``), for evaluation and transfer.
        self.g = TensorDictModule(
            ConcatMLP(g_dims, num_classes=g_classes, hidden_sizes=g_hidden_sizes, activation=activation),
            in_keys=g_in_keys,
            out_keys=[g_key],
        )
        #: ``h``: the shaping potential of a state (``potential``).
        self.h = TensorDictModule(
            ConcatMLP([observation_dim], hidden_sizes=h_hidden_sizes, activation=activation),
            in_keys=[observation_key],
            out_keys=[potential_key],
        )
        self.in_keys = list(dict.fromkeys([*g_in_keys, observation_key, next_observation_key, terminated_key]))
        self.out_keys = [g_key, potential_key, next_potential_key, out_key]

    @property
    def g_key(self) -> NestedKey:
        return self.g.out_keys[0]

    def forward(self, tensordict: TensorDictBase) -> TensorDictBase:
        terminated = tensordict.get(self.terminated_key, None)
        if terminated is None:
            raise KeyError(
                f"AIRLRewardNet: the termination flag {self.terminated_key!r} is missing (keys: "
                f"{sorted(map(str, tensordict.keys(True, True)))}). AIRL zeroes h(s') on termination only, so "
                "it needs ('next', 'terminated') apart from truncation; pass terminated_key=... if it lives "
                "elsewhere."
            )
        g = self.g(tensordict).get(self.g_key)
        h = self.h.module(tensordict.get(self.observation_key))
        h_next = self.h.module(tensordict.get(self.next_observation_key))
        terminated = terminated.reshape(h_next.shape).bool()
        # torch.where rather than (1 - terminated) * h': an overflowing h(s') after a termination must not
        # turn into NaN (0 * inf).
        f = g + self.discount * torch.where(terminated, torch.zeros_like(h_next), h_next) - h
        tensordict.set(self.potential_key, h)
        tensordict.set(self.next_potential_key, h_next)
        tensordict.set(self.out_key, f)
        return tensordict
