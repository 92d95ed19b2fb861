"""A learned reward as an artefact: weights, input keys, observation statistics, form and a description on disk.

Every IRL recipe (GAIL, AIRL, GCL, MaxEnt) writes ``<run dir>/reward/`` at each checkpoint and at the end;
:meth:`~torchrl_irl.rewards.transform.LearnedReward.from_run` turns it back into a TorchRL transform in one
call. The directory holds

* ``reward.json``: how to rebuild the network (builder name and its arguments), the form, the normalisation
  mode, the raw input keys the loaded transform reads, the env, the frames trained and a one-line description;
* ``reward.pt``: plain state dicts (network, transform statistics, observation statistics) and a probe -- a few
  transitions with the reward the *trained* transform gave them -- saved with ``torch.save`` and loaded with
  ``weights_only=True`` (no pickled code).

The network is rebuilt from a small registry of builders (:data:`BUILDERS`), never unpickled. A network that
read the frozen normalised observation (``observation_norm``) is wrapped in :class:`NormalisedInputs`, which
computes it from the raw ``observation`` with the stored statistics: the loaded reward reads the keys an env
writes, so a user cannot feed it the wrong one.
"""

from __future__ import annotations

import json
import logging
import os
import shutil
import tempfile
from collections.abc import Callable
from pathlib import Path
from typing import Any

import torch
from tensordict import TensorDict, TensorDictBase
from tensordict.nn import TensorDictModuleBase
from torch import nn

from torchrl_irl.envs import NORM_KEY
from torchrl_irl.integrity import replace_directory
from torchrl_irl.rewards.absorbing import AbsorbingState
from torchrl_irl.rewards.cost import CostNetwork, CostReward
from torchrl_irl.rewards.networks import AIRLRewardNet, make_discriminator

logger = logging.getLogger(__name__)

REWARD_DIR = "reward"
SPEC_FILE = "reward.json"
STATE_FILE = "reward.pt"
FORMAT_VERSION = 1

__all__ = [
    "BUILDERS",
    "REWARD_DIR",
    "NormalisedInputs",
    "StateRewardTable",
    "build_reward_network",
    "export_reward",
    "read_reward",
    "reward_network_spec",
]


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


class NormalisedInputs(TensorDictModuleBase):
    """Run ``module`` on raw observations: write ``observation_norm`` (root and ``next``) from ``observation``.

    ``(observation − loc) / scale`` -- the arithmetic of :meth:`torchrl_irl.envs.ObsNormStats.apply`, so the
    values equal those the network saw in training. ``in_keys`` are the module's with every ``observation_norm``
    replaced by the raw ``observation``.
    """

    def __init__(self, module: TensorDictModuleBase, loc: torch.Tensor, scale: torch.Tensor) -> None:
        super().__init__()
        self.module = module
        self.register_buffer("loc", loc.clone())
        self.register_buffer("scale", scale.clone())

        def raw(key):
            if key == NORM_KEY:
                return "observation"
            if isinstance(key, tuple) and key[-1] == NORM_KEY:
                return (*key[:-1], "observation")
            return key

        self.in_keys = list(dict.fromkeys(raw(_key(k)) for k in module.in_keys))
        self.out_keys = list(module.out_keys)

    def forward(self, tensordict: TensorDictBase) -> TensorDictBase:
        for prefix in ((), ("next",)):
            key = (*prefix, "observation")
            if key in tensordict.keys(include_nested=True):
                tensordict.set((*prefix, NORM_KEY), (tensordict.get(key) - self.loc) / self.scale)
        return self.module(tensordict)


def _key(key: Any) -> Any:
    if isinstance(key, list | tuple):
        key = tuple(key)
        return key[0] if len(key) == 1 else key
    return key


def _cost_reward(inner: TensorDictModuleBase, **kwargs: Any) -> CostReward:
    return CostReward(inner, **kwargs)


#: Builders a reward spec may name (nothing else is ever constructed from a file).
BUILDERS: dict[str, Callable[..., TensorDictModuleBase]] = {
    "make_discriminator": make_discriminator,
    "AIRLRewardNet": AIRLRewardNet,
    "CostNetwork": CostNetwork,
    "CostReward": _cost_reward,
    "StateRewardTable": StateRewardTable,
}


def _jsonable(value: Any) -> Any:
    if isinstance(value, tuple | list):
        return [_jsonable(v) for v in value]
    if isinstance(value, dict):
        return {k: _jsonable(v) for k, v in value.items()}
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
    spec: dict[str, Any] = {"builder": builder, "args": _jsonable(list(args)), "kwargs": _jsonable(kwargs)}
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
    kwargs = {k: (_key(v) if k.endswith("_key") and v is not None else v) for k, v in spec.get("kwargs", {}).items()}
    args = list(spec.get("args", []))
    if "inner" in spec:
        args.insert(0, build_reward_network(spec["inner"]))
    return BUILDERS[builder](*args, **kwargs)


def _plain(state: dict[str, Any]) -> dict[str, torch.Tensor]:
    return {k: v.detach().cpu().clone() for k, v in state.items()}


def export_reward(
    directory: str | os.PathLike,
    reward: Any,
    *,
    network_spec: dict[str, Any],
    description: str,
    obs_norm: Any | None = None,
    probe: TensorDictBase | None = None,
    env_id: str | None = None,
    frames: int | None = None,
) -> Path:
    """Write a trained :class:`~torchrl_irl.rewards.transform.LearnedReward` as an artefact, atomically.

    Args:
        directory: where to write (``<run dir>/reward``); an existing artefact is replaced only once the new
            one is complete.
        reward: the trained transform (its network, form, normalisation statistics and absorbing state).

    Keyword Args:
        network_spec: the :func:`reward_network_spec` the network was built from.
        description: one line saying what the reward is (algorithm, inputs, form, env, budget).
        obs_norm: the frozen :class:`~torchrl_irl.envs.ObsNormStats` the network's ``observation_norm`` input
            was computed with (``None`` when the network reads raw keys).
        probe: a few transitions with raw observations (and every key the loaded reward reads); their reward
            under the trained transform is stored beside them, and :func:`read_reward` users can check a reload
            reproduces it (``tests/rewards/test_artefact.py`` does).
        env_id, frames: recorded in ``reward.json``.
    """
    directory = Path(directory)
    network = reward.reward_network
    if obs_norm is None and any(
        _key(k) == NORM_KEY or (isinstance(_key(k), tuple) and _key(k)[-1] == NORM_KEY) for k in network.in_keys
    ):
        raise ValueError(
            f"export_reward: the network reads {NORM_KEY!r} but no obs_norm was given; pass the ObsNormStats it "
            "was trained with, or the exported reward could not be fed raw observations."
        )
    loaded_in_keys = (
        NormalisedInputs(network, obs_norm.loc, obs_norm.scale).in_keys
        if obs_norm is not None
        else [_key(k) for k in network.in_keys]
    )
    absorbing = reward.absorbing
    spec = {
        "format_version": FORMAT_VERSION,
        "description": description,
        "env_id": env_id,
        "frames": frames,
        "network": network_spec,
        "form": reward.form,
        "in_key": _jsonable(reward.in_key),
        "log_prob_key": _jsonable(reward.log_prob_key),
        "normalize": reward.normalize,
        "clip": reward.clip,
        "input_keys": _jsonable(loaded_in_keys),
        "observation_normalised": obs_norm is not None,
        "absorbing": None
        if absorbing is None
        else {"horizon": absorbing.horizon, "discount": absorbing.discount, "agent_decay": absorbing.agent_decay},
    }
    state: dict[str, Any] = {
        "network": _plain(network.state_dict()),
        "transform": _plain(reward.state_dict()),
    }
    if obs_norm is not None:
        state["obs_norm"] = {"loc": obs_norm.loc.clone(), "scale": obs_norm.scale.clone()}
    if probe is not None:
        probe = probe.detach().cpu()
        inputs = probe.clone()
        if obs_norm is not None:
            obs_norm.apply(inputs)
        was_frozen = bool(reward.frozen)
        reward.freeze()  # the probe must not move the running statistics of a run still training
        try:
            values = reward.compute_reward(inputs)
        finally:
            reward.frozen.fill_(was_frozen)
        state["probe"] = {
            "transitions": {".".join(k) if isinstance(k, tuple) else k: v for k, v in probe.items(True, True)},
            "reward": values.clone(),
        }
    directory.parent.mkdir(parents=True, exist_ok=True)
    stage = Path(tempfile.mkdtemp(dir=directory.parent, prefix=f".{directory.name}.stage-"))
    try:
        torch.save(state, stage / STATE_FILE)
        (stage / SPEC_FILE).write_text(json.dumps(spec, indent=2) + "\n")
        replace_directory(stage, directory)
    finally:
        if stage.exists():
            shutil.rmtree(stage)
    return directory


def resolve_reward_dir(path: str | os.PathLike) -> Path:
    """``path`` itself when it holds an artefact, else ``path/reward`` (a run directory)."""
    path = Path(path)
    for candidate in (path, path / REWARD_DIR):
        if (candidate / SPEC_FILE).exists() and (candidate / STATE_FILE).exists():
            return candidate
    raise FileNotFoundError(
        f"no exported reward at {path} (expected {path / REWARD_DIR / SPEC_FILE} and {STATE_FILE}). The GAIL, AIRL, "
        "GCL and MaxEnt recipes write it at each checkpoint and at the end of a run; pass that run directory."
    )


def read_reward(path: str | os.PathLike) -> tuple[dict[str, Any], dict[str, Any]]:
    """``(spec, state)`` of an artefact (``path``: the run directory or its ``reward/``); tensors only, no pickle."""
    directory = resolve_reward_dir(path)
    spec = json.loads((directory / SPEC_FILE).read_text())
    if spec.get("format_version") != FORMAT_VERSION:
        raise ValueError(
            f"{directory / SPEC_FILE}: format_version {spec.get('format_version')!r}, this torchrl_irl reads "
            f"{FORMAT_VERSION}. Re-export the reward with this version."
        )
    state = torch.load(directory / STATE_FILE, map_location="cpu", weights_only=True)
    return spec, state


def rebuild_network(spec: dict[str, Any], state: dict[str, Any], *, g_only: bool = False) -> TensorDictModuleBase:
    """The trained network (weights loaded, eval mode, no grad), wrapped to read raw observations if needed.

    ``g_only``: AIRL's unshaped ``g`` instead of the shaped ``f = g + γh' − h``.
    """
    network = build_reward_network(spec["network"])
    network.load_state_dict(state["network"])
    network.eval().requires_grad_(False)
    if g_only:
        if not isinstance(network, AIRLRewardNet):
            raise ValueError(
                f"form='g': only AIRL's reward network has an unshaped g, this artefact holds "
                f"{spec['network']['builder']!r} (form {spec['form']!r})."
            )
        network = network.g
    if spec.get("observation_normalised"):
        network = NormalisedInputs(network, state["obs_norm"]["loc"], state["obs_norm"]["scale"])
    return network


def rebuild_absorbing(spec: dict[str, Any]) -> AbsorbingState | None:
    cfg = spec.get("absorbing")
    if cfg is None:
        return None
    return AbsorbingState(int(cfg["horizon"]), discount=float(cfg["discount"]), agent_decay=float(cfg["agent_decay"]))


def probe_transitions(state: dict[str, Any]) -> tuple[TensorDictBase, torch.Tensor] | None:
    """The stored probe: ``(transitions, rewards the trained transform gave them)``, or None."""
    probe = state.get("probe")
    if probe is None:
        return None
    items = probe["transitions"]
    n = probe["reward"].shape[0]
    td = TensorDict({}, batch_size=[n])
    for name, value in items.items():
        td.set(tuple(name.split(".")) if "." in name else name, value)
    return td, probe["reward"]
