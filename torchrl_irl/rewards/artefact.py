"""A learned reward as an artefact: weights, input keys, observation statistics, form and a description on disk.

Every IRL recipe (GAIL, AIRL, DAC, GCL, MaxEnt, density, preference) writes ``<run dir>/reward/`` at each checkpoint
and at the end; :meth:`~torchrl_irl.rewards.transform.LearnedReward.from_run` turns it back into a TorchRL transform in
one call. The directory holds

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
absorbing state, and the network sees ``terminated`` cleared, as in the replay). The reward DAC's critic collects
*in* the absorbing state afterwards (the self-loop ``(s_a, 0, s_a)``) has no transition in an env that stops at
termination and is not added.

Reading an artefact back is verified like a checkpoint (:func:`load_reward`, which ``from_run`` calls): an
``integrity.json`` (sizes and SHA-256 of both files, :mod:`torchrl_irl.integrity`) is written with them and
checked first; every key of ``reward.json`` is checked for its type, and every size in it (layer widths, dims,
counts) against a bound, before anything is allocated; the network is built on the meta device and its tensors'
shapes compared with ``reward.pt`` before it is built for real; ``reward.pt`` is opened with
``torch.load(weights_only=True)`` only after the manifest check; and the stored probe is recomputed and compared
with the values both files recorded, so a ``reward.pt`` copied in from another run or seed is refused. Each
failure is one :class:`~torchrl_irl.integrity.IntegrityError` (a ``ValueError``) naming the file, what is wrong
and the fix. Artefacts of ``format_version`` 1, written before the manifest, load with a warning that their files
are unverified (their stored probe is still recomputed); a later version without its manifest is refused.

Why this file is long: it is the one definition of the format: its files and version, the keys of ``reward.json``
(``_SPEC_KEYS``) and of ``reward.pt`` beside the writer (:func:`export_reward`) and the reader that checks them, so a
key added to the writer cannot be missed by the checks. The parts that do not depend on those key tables are modules
of their own, and the names users import from here are still importable from here: the builders and network specs
(:mod:`torchrl_irl.rewards.network_spec`), the input adapters a loaded network is wrapped in
(:mod:`torchrl_irl.rewards.inputs`), the size bounds with the structural checks of JSON values, tensors and the
meta-device build (:mod:`torchrl_irl.rewards.artefact_checks`), and the verified reward read as another form or
normalisation than it was trained with (:mod:`torchrl_irl.rewards.artefact_forms`).
"""

from __future__ import annotations

import json
import logging
import math
import os
import shutil
import tempfile
from pathlib import Path
from typing import Any, TypeVar

import torch
from tensordict import TensorDict, TensorDictBase
from tensordict.nn import TensorDictModuleBase

from torchrl_irl.devices import module_device
from torchrl_irl.envs import NORM_KEY
from torchrl_irl.integrity import (
    MANIFEST_FILE,
    IntegrityError,
    read_json,
    replace_directory,
    verify_manifest,
    write_manifest,
)
from torchrl_irl.rewards.absorbing import AbsorbingState
from torchrl_irl.rewards.artefact_checks import (  # the bounds stay readable here as artefact.MAX_*
    FIX,
    MAX_HIDDEN_WIDTH,  # noqa: F401
    MAX_KEY_DEPTH,  # noqa: F401
    MAX_LAYERS,
    MAX_PARAMETERS,  # noqa: F401
    MAX_PROBE,
    MAX_SIZE,
    MAX_SPEC_BYTES,
    MAX_STATE_BYTES,
    build_checked_network,
    check_key,
    check_network_spec,
    json_isinstance,
    json_type_names,
    load_checked_stats,
    load_state,
    tensor_table,
)
from torchrl_irl.rewards.artefact_forms import normalisation_text, read_as_requested
from torchrl_irl.rewards.inputs import (
    NormalisedInputs,
    absorbing_features,
    inputs_view,
    nested_key,
    write_absorbing_features,
)
from torchrl_irl.rewards.network_spec import (
    BUILDERS,
    StateRewardTable,
    build_reward_network,
    jsonable,
    reward_network_spec,
)

logger = logging.getLogger(__name__)

REWARD_DIR = "reward"
SPEC_FILE = "reward.json"
STATE_FILE = "reward.pt"
FORMAT_VERSION = 2  # 2: integrity.json and the probe's rewards in reward.json
_LEGACY_VERSIONS = (1,)  # read with a warning (no manifest to check)
# the probe recomputed on load vs the values stored at export: a GPU-trained reward reloaded on the CPU differs in
# its last bits; another run's or seed's network differs by far more
PROBE_RTOL = 1e-3
PROBE_ATOL = 1e-4

_R = TypeVar("_R")

__all__ = [
    "BUILDERS",
    "REWARD_DIR",
    "NormalisedInputs",
    "StateRewardTable",
    "absorbing_features",
    "build_reward_network",
    "export_reward",
    "load_reward",
    "probe_transitions",
    "read_reward",
    "resolve_reward_dir",
    "reward_network_spec",
    "write_absorbing_features",
]


def _plain(state: dict[str, Any]) -> dict[str, torch.Tensor]:
    return {k: v.detach().cpu().clone() for k, v in state.items()}


# ---------------------------------------------------------------------------------------------- writing


def export_reward(
    directory: str | os.PathLike,
    reward: Any,
    *,
    network_spec: dict[str, Any],
    description: str,
    probe: TensorDictBase,
    obs_norm: Any | None = None,
    env_id: str | None = None,
    frames: int | None = None,
    absorbing_key: str | None = None,
    absorbing_on_termination: bool = True,
    refused_forms: dict[str, str] | None = None,
) -> Path:
    """Write a trained :class:`~torchrl_irl.rewards.transform.LearnedReward` as an artefact, atomically.

    Why it is long: one sequence a reader checks in reverse (the inputs refused, the probe's rewards computed with
    the statistics frozen, the spec and weights staged, the manifest, then the atomic replace); split, that
    order would be harder to check against :func:`load_reward`.

    Args:
        directory: where to write (``<run dir>/reward``); an existing artefact is replaced only once the new
            one is complete.
        reward: the trained transform (its network, form, normalisation statistics and absorbing state).

    Keyword Args:
        network_spec: the :func:`reward_network_spec` the network was built from.
        description: one line saying what the reward is (algorithm, inputs, form, env, budget).
        probe: a few transitions with raw observations (and every key the loaded reward reads). Their reward
            under the trained transform is stored in ``reward.pt`` beside them and in ``reward.json``; every
            load (:func:`load_reward`) recomputes it and refuses an artefact that does not reproduce it.
        obs_norm: the frozen :class:`~torchrl_irl.envs.ObsNormStats` the network's ``observation_norm`` input
            was computed with (``None`` when the network reads raw keys).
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
        nested_key(k) == NORM_KEY or (isinstance(nested_key(k), tuple) and nested_key(k)[-1] == NORM_KEY)
        for k in network.in_keys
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
    if not isinstance(probe, TensorDictBase) or probe.batch_dims != 1 or not 1 <= probe.shape[0] <= MAX_PROBE:
        raise ValueError(
            f"export_reward: probe: expected a TensorDict of 1 to {MAX_PROBE} transitions (batch_dims 1), got "
            f"{type(probe).__name__} {tuple(getattr(probe, 'shape', ()))}; every load recomputes its rewards."
        )
    loaded_in_keys = (
        NormalisedInputs(
            network, obs_norm.loc, obs_norm.scale, absorbing_key=absorbing_key, on_termination=absorbing_on_termination
        ).in_keys
        if obs_norm is not None
        else [nested_key(k) for k in network.in_keys]
    )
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
    values = values.to(torch.float32).reshape(probe.shape[0], 1)
    if not bool(torch.isfinite(values).all()):
        raise ValueError(
            f"export_reward: the trained reward is not finite on the probe ({int((~torch.isfinite(values)).sum())} "
            f"of {values.numel()} values); an artefact that cannot be checked on load is not written."
        )
    absorbing = reward.absorbing
    spec = {
        "format_version": FORMAT_VERSION,
        "description": description,
        "env_id": env_id,
        "frames": frames,
        "network": network_spec,
        "form": reward.form,
        "in_key": jsonable(reward.in_key),
        "log_prob_key": jsonable(reward.log_prob_key),
        "normalize": reward.normalize,
        "clip": reward.clip,
        "input_keys": jsonable(loaded_in_keys),
        "observation_normalised": obs_norm is not None,
        "absorbing_indicator_key": absorbing_key,
        "absorbing_on_termination": bool(absorbing_on_termination),
        "refused_forms": dict(refused_forms or {}),
        "absorbing": None
        if absorbing is None
        else {"horizon": absorbing.horizon, "discount": absorbing.discount, "agent_decay": absorbing.agent_decay},
        # the probe's rewards here too: a reward.pt swapped in from another run does not reproduce them
        "probe": {"count": int(probe.shape[0]), "reward": values.reshape(-1).tolist()},
    }
    state: dict[str, Any] = {
        "network": _plain(network.state_dict()),
        "transform": _plain(reward.state_dict()),
        "probe": {
            "transitions": {".".join(k) if isinstance(k, tuple) else k: v for k, v in probe.items(True, True)},
            "reward": values.clone(),
        },
    }
    if obs_norm is not None:
        state["obs_norm"] = {"loc": obs_norm.loc.detach().cpu().clone(), "scale": obs_norm.scale.detach().cpu().clone()}
    directory.parent.mkdir(parents=True, exist_ok=True)
    stage = Path(tempfile.mkdtemp(dir=directory.parent, prefix=f".{directory.name}.stage-"))
    try:
        torch.save(state, stage / STATE_FILE)
        (stage / SPEC_FILE).write_text(json.dumps(spec, indent=2) + "\n")
        write_manifest(stage)  # sizes + SHA-256 of both files, checked before either is read back
        replace_directory(stage, directory)
    finally:
        if stage.exists():
            shutil.rmtree(stage)
    return directory


# ---------------------------------------------------------------------------------------------- reading

_NONE = type(None)
# key: (accepted JSON types, required in format_version 1 artefacts); every key is required from version 2 on
_SPEC_KEYS: dict[str, tuple[tuple[type, ...], bool]] = {
    "format_version": ((int,), True),
    "description": ((str,), True),
    "env_id": ((str, _NONE), False),
    "frames": ((int, _NONE), False),
    "network": ((dict,), True),
    "form": ((str,), True),
    "in_key": ((str, list), True),
    "log_prob_key": ((str, list, _NONE), False),
    "normalize": ((str,), True),
    "clip": ((int, float, _NONE), True),
    "input_keys": ((list,), False),
    "observation_normalised": ((bool,), False),
    "absorbing_indicator_key": ((str, _NONE), False),
    "absorbing_on_termination": ((bool,), False),
    "refused_forms": ((dict,), False),
    "absorbing": ((dict, _NONE), False),
    "probe": ((dict,), False),
}
_STATE_KEYS = {"network", "transform", "obs_norm", "probe"}


def resolve_reward_dir(path: str | os.PathLike) -> Path:
    """``path`` itself when it holds an artefact, else ``path/reward`` (a run directory)."""
    path = Path(path)
    for candidate in (path, path / REWARD_DIR):
        if (candidate / SPEC_FILE).is_file() or (candidate / STATE_FILE).is_file():
            return candidate
    raise FileNotFoundError(
        f"no exported reward at {path} (expected {path / REWARD_DIR / SPEC_FILE} and {STATE_FILE}). The GAIL, AIRL, "
        "DAC, GCL, IQ-Learn and MaxEnt recipes write it at each checkpoint and at the end of a run; pass that run "
        "directory."
    )


def _check_file_sizes(directory: Path) -> None:
    """Each file present and no larger than an exported reward can be: checked before any byte is read."""
    for name, limit in ((SPEC_FILE, MAX_SPEC_BYTES), (STATE_FILE, MAX_STATE_BYTES), (MANIFEST_FILE, MAX_SPEC_BYTES)):
        file = directory / name
        if not file.is_file():
            if name == MANIFEST_FILE and not file.exists():
                continue  # format_version 1 artefacts have none (read_reward decides)
            raise IntegrityError(f"{file}: missing or not a regular file; an exported reward holds it. {FIX}")
        size = file.stat().st_size
        if size > limit:
            raise IntegrityError(
                f"{file}: {size} bytes, above the {limit} an exported reward's {name} may hold (not written by this "
                f"library, or another file). {FIX}"
            )


def _check_spec(spec: Any, file: Path) -> int:
    """Every key of ``reward.json`` present (for its version), of its type, and bounded; returns the version."""
    if not isinstance(spec, dict):
        raise IntegrityError(f"{file}: expected a JSON object, got {json_type_names((type(spec),))}. {FIX}")
    version = spec.get("format_version")
    if not json_isinstance(version, (int,)) or version not in (*_LEGACY_VERSIONS, FORMAT_VERSION):
        raise IntegrityError(
            f"{file}: format_version {version!r}, this torchrl_irl reads {[*_LEGACY_VERSIONS, FORMAT_VERSION]}. "
            "Re-export the reward with this version (rerun the recipe that wrote it)."
        )
    legacy = version in _LEGACY_VERSIONS
    unknown = sorted(set(spec) - set(_SPEC_KEYS))
    if unknown and not legacy:
        raise IntegrityError(f"{file}: unknown keys {unknown} (format_version {version} has {list(_SPEC_KEYS)}). {FIX}")
    for key, (types, required_v1) in _SPEC_KEYS.items():
        if key not in spec:
            if required_v1 or not legacy:
                raise IntegrityError(f"{file}: missing key {key!r} ({json_type_names(types)}). {FIX}")
            continue
        if not json_isinstance(spec[key], types):
            raise IntegrityError(
                f"{file}: {key!r}: expected {json_type_names(types)}, got {json_type_names((type(spec[key]),))} "
                f"{spec[key]!r:.80}. {FIX}"
            )
    check_network_spec(spec["network"], "network", file)
    check_key(spec["in_key"], "in_key", file)
    if spec.get("log_prob_key") is not None:
        check_key(spec["log_prob_key"], "log_prob_key", file)
    if spec.get("absorbing_indicator_key") is not None:
        check_key(spec["absorbing_indicator_key"], "absorbing_indicator_key", file)
    keys = spec.get("input_keys", [])
    if len(keys) > MAX_LAYERS:
        raise IntegrityError(f"{file}: input_keys: {len(keys)} keys, at most {MAX_LAYERS} accepted. {FIX}")
    for i, key in enumerate(keys):
        check_key(key, f"input_keys[{i}]", file)
    clip = spec["clip"]
    if clip is not None and not (math.isfinite(clip) and clip > 0):
        raise IntegrityError(f"{file}: clip: expected a positive finite bound or null, got {clip!r}. {FIX}")
    refused = spec.get("refused_forms", {})
    if not all(isinstance(k, str) and isinstance(v, str) for k, v in refused.items()):
        raise IntegrityError(f"{file}: refused_forms: expected an object of strings (form: reason). {FIX}")
    absorbing = spec.get("absorbing")
    if absorbing is not None:
        horizon, discount, decay = (absorbing.get(k) for k in ("horizon", "discount", "agent_decay"))
        if not (
            json_isinstance(horizon, (int,))
            and 1 <= horizon <= MAX_SIZE
            and json_isinstance(discount, (float,))
            and 0 <= discount <= 1
            and json_isinstance(decay, (float,))
            and 0 <= decay < 1
        ):
            raise IntegrityError(
                f"{file}: absorbing: expected horizon an integer in [1, {MAX_SIZE}], discount in [0, 1] and "
                f"agent_decay in [0, 1), got {absorbing!r:.120}. {FIX}"
            )
    if "probe" in spec:
        count, values = spec["probe"].get("count"), spec["probe"].get("reward")
        if not (json_isinstance(count, (int,)) and 1 <= count <= MAX_PROBE):
            raise IntegrityError(f"{file}: probe.count: expected an integer in [1, {MAX_PROBE}], got {count!r}. {FIX}")
        if not (
            isinstance(values, list)
            and len(values) == count
            and all(json_isinstance(v, (float,)) and math.isfinite(v) for v in values)
        ):
            raise IntegrityError(f"{file}: probe.reward: expected {count} finite numbers. {FIX}")
    return version


def _check_state(state: Any, spec: dict[str, Any], file: Path) -> None:
    """The structure of ``reward.pt``: named tensors where tensors belong, sizes consistent with ``reward.json``."""
    if not isinstance(state, dict) or not all(isinstance(k, str) for k in state):
        raise IntegrityError(f"{file}: expected a table of state dicts, got {type(state).__name__}. {FIX}")
    missing = sorted({"network", "transform"} - set(state))
    unknown = sorted(set(state) - _STATE_KEYS)
    if missing or unknown:
        raise IntegrityError(f"{file}: missing entries {missing}, unknown entries {unknown}. {FIX}")
    tensor_table(state["network"], "network", file)
    tensor_table(state["transform"], "transform", file)
    if spec.get("observation_normalised"):
        norm = tensor_table(state.get("obs_norm"), "obs_norm", file)
        loc, scale = norm.get("loc"), norm.get("scale")
        if (
            loc is None
            or scale is None
            or set(norm) != {"loc", "scale"}
            or loc.ndim != 1
            or loc.shape != scale.shape
            or not loc.is_floating_point()
            or not scale.is_floating_point()
            or not bool(torch.isfinite(loc).all())
            or not bool((scale > 0).all() & torch.isfinite(scale).all())
        ):
            raise IntegrityError(
                f"{file}: obs_norm: expected 'loc' and 'scale', float vectors of one shape, finite, scale > 0 "
                f"(reward.json says the network reads normalised observations). {FIX}"
            )
    probe = state.get("probe")
    if probe is None:
        if spec["format_version"] not in _LEGACY_VERSIONS:
            raise IntegrityError(f"{file}: no 'probe' (every exported reward stores one to check its loads). {FIX}")
        return
    if not isinstance(probe, dict) or set(probe) != {"transitions", "reward"}:
        raise IntegrityError(f"{file}: probe: expected 'transitions' and 'reward'. {FIX}")
    transitions = tensor_table(probe["transitions"], "probe.transitions", file)
    reward = probe["reward"]
    n = spec["probe"]["count"] if "probe" in spec else (reward.shape[0] if isinstance(reward, torch.Tensor) else 0)
    if not isinstance(reward, torch.Tensor) or reward.shape != (n, 1) or not reward.is_floating_point():
        raise IntegrityError(
            f"{file}: probe.reward: expected float rewards of shape ({n}, 1) (reward.json's probe count), got "
            f"{tuple(reward.shape) if isinstance(reward, torch.Tensor) else type(reward).__name__}. {FIX}"
        )
    if not 1 <= n <= MAX_PROBE:
        raise IntegrityError(f"{file}: probe: {n} transitions, expected 1 to {MAX_PROBE}. {FIX}")
    bad = [name for name, v in transitions.items() if v.ndim < 1 or v.shape[0] != n]
    if bad or not transitions:
        raise IntegrityError(
            f"{file}: probe.transitions: {bad or 'none'} do not hold one row per transition ({n}). {FIX}"
        )


def _read(directory: Path) -> tuple[dict[str, Any], dict[str, Any]]:
    _check_file_sizes(directory)
    verified = (directory / MANIFEST_FILE).exists()
    if verified:
        verify_manifest(directory, fix=FIX)  # before a byte of reward.json or reward.pt is interpreted
    spec = read_json(directory / SPEC_FILE, what="reward spec", fix=FIX)
    version = _check_spec(spec, directory / SPEC_FILE)
    if not verified:
        if version not in _LEGACY_VERSIONS:
            raise IntegrityError(
                f"{directory}: no {MANIFEST_FILE}; format_version {version} artefacts are always written with one "
                f"(sizes and SHA-256 of reward.json and reward.pt), so it was removed. {FIX}"
            )
        logger.warning(
            "%s: exported before reward artefacts carried an integrity manifest (format_version %d): its files are "
            "unverified; its stored probe is recomputed and checked. Rerun the recipe to re-export it.",
            directory,
            version,
        )
    state = load_state(directory / STATE_FILE)
    _check_state(state, spec, directory / STATE_FILE)
    return spec, state


def read_reward(path: str | os.PathLike) -> tuple[dict[str, Any], dict[str, Any]]:
    """``(spec, state)`` of an artefact (``path``: the run directory or its ``reward/``), verified, pickle-free.

    Checked before anything is interpreted: each file's size against its bound, then the integrity manifest
    (sizes and SHA-256 of ``reward.json`` and ``reward.pt``; an artefact of format_version 1, written before it
    existed, loads with a warning), then every key and bound of ``reward.json``, then ``reward.pt`` is opened with
    ``torch.load(weights_only=True)`` and its structure checked. :func:`load_reward` also rebuilds the network and
    recomputes the stored probe.

    Raises:
        FileNotFoundError: no artefact at ``path``.
        IntegrityError: (a ``ValueError``) any file missing, altered, truncated, garbage, of the wrong shape, or
            holding pickled objects; the message names the file.
    """
    return _read(resolve_reward_dir(path))


def rebuild_absorbing(spec: dict[str, Any]) -> AbsorbingState | None:
    absorbing = spec.get("absorbing")
    if absorbing is None:
        return None
    return AbsorbingState(
        int(absorbing["horizon"]), discount=float(absorbing["discount"]), agent_decay=float(absorbing["agent_decay"])
    )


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


def _check_probe(reward: Any, spec: dict[str, Any], state: dict[str, Any], directory: Path) -> None:
    """Recompute the stored probe with the trained transform; refuse ``reward.pt`` where it does not reproduce the
    values ``reward.json`` and ``reward.pt`` recorded (another run's or seed's file, or altered weights)."""
    state_file = directory / STATE_FILE
    stored = probe_transitions(state)
    if stored is None:  # format_version 1 without a probe
        logger.warning(
            "%s: no stored probe; the loaded reward could not be checked against its trained values.", state_file
        )
        return
    transitions, recorded = stored
    try:
        got = reward.compute_reward(transitions.clone())
    except (KeyError, RuntimeError, ValueError, IndexError, TypeError) as err:
        first = (str(err).strip().splitlines() or [""])[0][:200]
        raise IntegrityError(
            f"{state_file}: the network reward.json describes cannot price the stored probe ({type(err).__name__}: "
            f"{first}). {FIX}"
        ) from None
    expected = [("reward.pt's stored probe rewards", recorded.to(torch.float32))]
    if "probe" in spec:
        values = torch.tensor(spec["probe"]["reward"], dtype=torch.float32).reshape(-1, 1)
        expected.insert(0, ("the probe rewards reward.json records", values))
    got = got.detach().to(torch.float32).reshape(-1, 1)
    for what, want in expected:
        close = torch.isclose(got, want, rtol=PROBE_RTOL, atol=PROBE_ATOL) if got.shape == want.shape else None
        if close is None or not bool(close.all()):
            row = 0 if close is None else int((~close).reshape(-1).nonzero()[0])
            have = f"{float(got.reshape(-1)[row]):.6g}" if row < got.numel() else "none"
            raise IntegrityError(
                f"{state_file}: its network does not reproduce {what} (probe row {row}: {have} instead of "
                f"{float(want.reshape(-1)[row]):.6g}): reward.pt is not the file this artefact was exported with "
                f"(another run's or seed's copy, or altered). {FIX}"
            )


def load_reward(
    path: str | os.PathLike,
    reward_cls: type[_R],
    *,
    form: str | None = None,
    actor: TensorDictModuleBase | None = None,
    normalize: str | None = None,
) -> _R:
    """An exported reward as a ``reward_cls`` (:class:`~torchrl_irl.rewards.transform.LearnedReward`) transform,
    verified: what :meth:`~torchrl_irl.rewards.transform.LearnedReward.from_run` returns (its docstring has the
    forms and when to use each).

    Order: :func:`read_reward` (sizes, integrity manifest, every key of ``reward.json``, pickle-free
    ``reward.pt``); the network built on the meta device, its parameter count bounded and its tensors' shapes
    checked against ``reward.pt``; the trained transform rebuilt and the stored probe recomputed (to a relative
    ``PROBE_RTOL``: a GPU-trained reward reloaded on the CPU differs in the last bits); then the requested form.

    Raises:
        FileNotFoundError: no artefact at ``path``.
        IntegrityError: (a ``ValueError``) a file missing, altered, swapped, malformed or too large; names it.
        ValueError: a form the exported network cannot give, or one the artefact refuses.
    """
    directory = resolve_reward_dir(path)
    spec, state = _read(directory)
    spec_file, state_file = directory / SPEC_FILE, directory / STATE_FILE
    network = build_checked_network(spec["network"], state["network"], spec_file=spec_file, state_file=state_file)
    trained = spec["form"]
    log_prob_key = nested_key(spec.get("log_prob_key") or "action_log_prob")
    try:
        absorbing = rebuild_absorbing(spec)
        base = reward_cls(
            inputs_view(network, spec, state),
            form=trained,
            in_key=nested_key(spec["in_key"]),
            log_prob_key=log_prob_key,
            normalize=spec["normalize"],
            clip=spec["clip"],
            absorbing=absorbing,
        )
    except (TypeError, ValueError) as err:
        raise IntegrityError(f"{spec_file}: the trained transform it describes is refused: {err} {FIX}") from None
    load_checked_stats(base, state["transform"], state_file)
    base.freeze()
    _check_probe(base, spec, state, directory)

    form = trained if form is None else form
    normalize = spec["normalize"] if normalize is None else normalize
    refused = spec.get("refused_forms") or {}
    if form in refused:
        raise ValueError(f"form={form!r}: refused for the reward at {path}: {refused[form]}")
    if form == trained and normalize == spec["normalize"] and actor is None:
        out = base
    else:
        out = read_as_requested(
            base, network, spec, state, state_file, reward_cls, form=form, normalize=normalize, actor=actor
        )
    if form != trained:
        logger.info(
            "LearnedReward.from_run: form %r instead of the trained %r; normalisation statistics start afresh.",
            form,
            trained,
        )
    same_stats = form == trained and normalize == spec["normalize"]
    read_as = "" if form == trained else f"; read as form {form!r} (trained {trained!r})"
    out.description = f"{spec['description']}{read_as}; {normalisation_text(out, trained_statistics=same_stats)}"
    out.artefact = spec
    return out
