"""Reward networks as JSON: the builders a reward artefact may name, the spec written beside the weights, the build.

A reward artefact (:mod:`torchrl_irl.rewards.artefact`) stores how to rebuild its network, never the network pickled:
:func:`reward_network_spec` describes ``builder(*args, **kwargs)`` in plain JSON values, and
:func:`build_reward_network` calls the builder it names from :data:`BUILDERS` (nothing else is ever constructed from
a file). A recipe builds its network from the spec it exports, so what is exported is exactly what was trained.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import torch
from tensordict import TensorDictBase
from tensordict.nn import TensorDictModuleBase
from torch import nn

from torchrl_irl.rewards.cost import CostNetwork, CostReward
from torchrl_irl.rewards.density import KernelDensityReward
from torchrl_irl.rewards.inputs import nested_key
from torchrl_irl.rewards.networks import AIRLRewardNet, make_discriminator
from torchrl_irl.rewards.preference import make_reward_network
from torchrl_irl.rewards.soft_q import SoftQActorReward, SoftQReward

__all__ = ["BUILDERS", "StateRewardTable", "build_reward_network", "jsonable", "reward_network_spec"]


class StateRewardTable(TensorDictModuleBase):
    """A reward per state of a finite MDP, ``r(s) = table[s]``, read from the integer ``state`` key.

    The learned reward of the tabular recipes (MaxEnt, Deep MaxEnt, apprenticeship learning) as a TensorDict
    module, for :class:`~torchrl_irl.rewards.transform.LearnedReward` (``form="g"``) on a
    :class:`~torchrl_irl.tabular.FiniteMDPEnv`.

    Args:
        num_states: number of states ``S``.

    Keyword Args:
        state_key: the state index read. Default ``"state"``.
        out_key: key written (``[*batch, 1]``). Default ``"reward_g"``.
    """

    def __init__(self, num_states: int, *, state_key: str = "state", out_key: str = "reward_g") -> None:
        super().__init__()
        self.table = nn.Parameter(torch.zeros(int(num_states)))
        self.in_keys = [state_key]
        self.out_keys = [out_key]

    def forward(self, tensordict: TensorDictBase) -> TensorDictBase:
        state = tensordict.get(self.in_keys[0]).long()
        tensordict.set(self.out_keys[0], self.table[state].reshape(*state.shape[: tensordict.batch_dims], 1))
        return tensordict


def _cost_reward(inner: TensorDictModuleBase, **kwargs: Any) -> CostReward:
    return CostReward(inner, **kwargs)


#: Builders a reward spec may name (nothing else is ever constructed from a file).
BUILDERS: dict[str, Callable[..., TensorDictModuleBase]] = {
    "make_discriminator": make_discriminator,
    "AIRLRewardNet": AIRLRewardNet,
    "CostNetwork": CostNetwork,
    "CostReward": _cost_reward,
    "StateRewardTable": StateRewardTable,
    "SoftQReward": SoftQReward,
    "KernelDensityReward": KernelDensityReward,
    "make_reward_network": make_reward_network,
    "SoftQActorReward": SoftQActorReward,
}


def jsonable(value: Any) -> Any:
    if isinstance(value, tuple | list):
        return [jsonable(v) for v in value]
    if isinstance(value, dict):
        return {k: jsonable(v) for k, v in value.items()}
    if value is None or isinstance(value, bool | int | float | str):
        return value
    if hasattr(value, "item"):  # numpy / torch scalars
        return value.item()
    raise TypeError(f"reward spec: {value!r} ({type(value).__name__}) is not JSON-serialisable; pass plain values.")


def reward_network_spec(builder: str, *args: Any, inner: dict | None = None, **kwargs: Any) -> dict[str, Any]:
    """A JSON description of a reward network: ``builder(*args, **kwargs)`` (``inner`` built first and passed
    as the first argument, e.g. the :class:`CostNetwork` of a :class:`CostReward`).

    Build the network with :func:`build_reward_network` from the same spec, so what is exported is exactly what
    was trained.

    Examples:
        >>> spec = reward_network_spec("make_discriminator", 3, 1, hidden_sizes=(16,))
        >>> build_reward_network(spec).out_keys
        ['logits_expert_is_high']
    """
    if builder not in BUILDERS:
        raise ValueError(f"builder: expected one of {sorted(BUILDERS)}, got {builder!r}.")
    spec: dict[str, Any] = {"builder": builder, "args": jsonable(list(args)), "kwargs": jsonable(kwargs)}
    if inner is not None:
        spec["inner"] = inner
    return spec


def build_reward_network(spec: dict[str, Any]) -> TensorDictModuleBase:
    """Build the network a :func:`reward_network_spec` describes (only :data:`BUILDERS` are ever called)."""
    builder = spec.get("builder")
    if builder not in BUILDERS:
        raise ValueError(
            f"reward spec: builder {builder!r} is not one of {sorted(BUILDERS)}; the artefact was written by another "
            "version of torchrl_irl or by hand."
        )
    kwargs = {
        k: (nested_key(v) if k.endswith("_key") and v is not None else v) for k, v in spec.get("kwargs", {}).items()
    }
    args = list(spec.get("args", []))
    if "inner" in spec:
        args.insert(0, build_reward_network(spec["inner"]))
    return BUILDERS[builder](*args, **kwargs)
