"""A learned reward as an artefact: weights, input keys, observation statistics, form and a description on disk.

Every IRL recipe (GAIL, AIRL, DAC, GCL, MaxEnt) writes ``<run dir>/reward/`` at each checkpoint and at the end;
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

DAC runs (``recipes/dac``) train their discriminator on ``observation_dac = [observation_norm, absorbing
indicator]`` (:mod:`torchrl_irl.trainers.dac_data`); their artefact names that key (``absorbing_indicator_key``)
and the loaded reward builds it from the raw observations with :func:`absorbing_features`, the arithmetic the
replay used: indicator 0 on every real state, and on ``next`` the absorbing state ``[0, ..., 0, 1]`` where
``("next", "terminated")`` is set -- a terminating transition is priced as DAC priced it (its next state is the
absorbing state, and the network sees ``terminated`` cleared, as in the replay). The reward DAC's critic collects *in* the absorbing state afterwards (the self-loop
``(s_a, 0, s_a)``) has no transition in an env that stops at termination and is not added.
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

from torchrl_irl.devices import module_device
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
    "absorbing_features",
    "build_reward_network",
    "export_reward",
    "read_reward",
    "reward_network_spec",
    "write_absorbing_features",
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


def absorbing_features(obs: torch.Tensor, absorbing: torch.Tensor) -> torch.Tensor:
    """DAC's observation with the absorbing indicator: ``[obs, 0]`` on real states, ``[0, ..., 0, 1]`` on ``s_a``.

    ``absorbing``: bool ``[*, 1]``. The one definition the replay rows (:mod:`torchrl_irl.trainers.dac_data`) and
    an exported DAC reward share, so a reloaded reward sees bitwise the inputs the discriminator was trained on.

    Examples:
        >>> absorbing_features(torch.tensor([[2.0, 3.0]]), torch.tensor([[True]])).tolist()
        [[0.0, 0.0, 1.0]]
    """
    flag = absorbing.to(obs.dtype)
    return torch.cat([obs * (1 - flag), flag], -1)


def write_absorbing_features(
    tensordict: TensorDictBase, key: str, *, on_termination: bool = True, obs_key: str = NORM_KEY
) -> TensorDictBase:
    """DAC's view of raw-keyed transitions, in place: ``key`` = :func:`absorbing_features` of ``obs_key``.

    Indicator 0 at the root; under ``next`` the absorbing state where ``("next", "terminated")`` is set
    (``on_termination``: a DAC run with ``absorbing_state=true``; 0 where the flag is absent or it is off), and then
    ``("next", "terminated")`` is replaced by a cleared flag (a new tensor), as in the replay rows of
    :func:`~torchrl_irl.trainers.dac_data.dac_transitions`: the episode goes on in the absorbing state, so AIRL's
    ``γ·h(s_a)`` counts on the terminating transition.
    """
    keys = tensordict.keys(include_nested=True)
    for prefix in ((), ("next",)):
        if (*prefix, obs_key) not in keys:
            continue
        obs = tensordict.get((*prefix, obs_key))
        flag = torch.zeros(*obs.shape[:-1], 1, dtype=torch.bool, device=obs.device)
        if prefix and on_termination and ("next", "terminated") in keys:
            flag = tensordict.get(("next", "terminated")).reshape(flag.shape).bool()
        tensordict.set((*prefix, key), absorbing_features(obs, flag))
    if on_termination and ("next", "terminated") in keys:
        tensordict.set(("next", "terminated"), torch.zeros_like(tensordict.get(("next", "terminated"))))
    return tensordict


class NormalisedInputs(TensorDictModuleBase):
    """Run ``module`` on raw observations: write ``observation_norm`` (root and ``next``) from ``observation``.

    ``(observation − loc) / scale`` -- the arithmetic of :meth:`torchrl_irl.envs.ObsNormStats.apply`, so the
    values equal those the network saw in training. ``in_keys`` are the module's with every ``observation_norm``
    replaced by the raw ``observation``.

    ``absorbing_key`` (a DAC reward): the module reads ``absorbing_key`` = :func:`absorbing_features` of
    ``observation_norm`` instead (written by :func:`write_absorbing_features`, ``on_termination`` as there);
    where it reads the next one with ``on_termination``, ``("next", "terminated")`` is read too (and the module
    sees it cleared, as the replay rows were).
    """

    def __init__(
        self,
        module: TensorDictModuleBase,
        loc: torch.Tensor,
        scale: torch.Tensor,
        *,
        absorbing_key: str | None = None,
        on_termination: bool = True,
    ) -> None:
        super().__init__()
        self.module = module
        self.register_buffer("loc", loc.clone())
        self.register_buffer("scale", scale.clone())
        self.absorbing_key = absorbing_key
        self.on_termination = bool(on_termination)
        normed = {NORM_KEY} if absorbing_key is None else {NORM_KEY, absorbing_key}

        def raw(key):
            if key in normed:
                return ["observation"]
            if isinstance(key, tuple) and key[-1] in normed:
                reads_flag = on_termination and key[-1] == absorbing_key and key[:-1] == ("next",)
                extra = [("next", "terminated")] if reads_flag else []
                return [(*key[:-1], "observation"), *extra]
            return [key]

        self.in_keys = list(dict.fromkeys(k for key in module.in_keys for k in raw(_key(key))))
        self.out_keys = list(module.out_keys)

    def forward(self, tensordict: TensorDictBase) -> TensorDictBase:
        for prefix in ((), ("next",)):
            key = (*prefix, "observation")
            if key in tensordict.keys(include_nested=True):
                tensordict.set((*prefix, NORM_KEY), (tensordict.get(key) - self.loc) / self.scale)
        if self.absorbing_key is not None:
            write_absorbing_features(tensordict, self.absorbing_key, on_termination=self.on_termination)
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
    absorbing_key: str | None = None,
    absorbing_on_termination: bool = True,
    refused_forms: dict[str, str] | None = None,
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
        absorbing_key: the network reads DAC's ``[observation_norm, absorbing indicator]`` under this key
            (module docstring); the loaded reward builds it from raw observations. ``absorbing_on_termination``:
            a terminated transition's next state was the absorbing state (DAC's ``absorbing_state=true``).
        refused_forms: ``{form: why}``, forms :meth:`~torchrl_irl.rewards.transform.LearnedReward.from_run`
            refuses for this artefact, with the reason it gives.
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
    if absorbing_key is not None and obs_norm is None:
        raise ValueError(
            f"export_reward: absorbing_key={absorbing_key!r} is built from observation_norm; pass the obs_norm the "
            "network was trained with."
        )
    loaded_in_keys = (
        NormalisedInputs(
            network, obs_norm.loc, obs_norm.scale, absorbing_key=absorbing_key, on_termination=absorbing_on_termination
        ).in_keys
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
        "absorbing_indicator_key": absorbing_key,
        "absorbing_on_termination": bool(absorbing_on_termination),
        "refused_forms": dict(refused_forms or {}),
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
        if absorbing_key is not None:
            write_absorbing_features(inputs, absorbing_key, on_termination=absorbing_on_termination)
        was_frozen = bool(reward.frozen)
        reward.freeze()  # the probe must not move the running statistics of a run still training
        try:
            values = reward.compute_reward(inputs.to(module_device(network))).cpu()  # a network on a GPU: moved once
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
        "DAC, GCL and MaxEnt recipes write it at each checkpoint and at the end of a run; pass that run directory."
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
        network = NormalisedInputs(
            network,
            state["obs_norm"]["loc"],
            state["obs_norm"]["scale"],
            absorbing_key=spec.get("absorbing_indicator_key"),
            on_termination=spec.get("absorbing_on_termination", True),
        )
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
