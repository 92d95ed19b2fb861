"""The checks a reward artefact's contents pass before any of it is used: size bounds, JSON and tensor structure,
the pickle-free read of ``reward.pt``, and the network built on the meta device before it is built for real.

:mod:`torchrl_irl.rewards.artefact` defines the format (its files, the keys of ``reward.json``, the writer and the
reader, which calls these); what is here does not depend on that key table. Every failure is one
:class:`~torchrl_irl.integrity.IntegrityError` (a ``ValueError``) naming the file, what is wrong and :data:`FIX`.
"""

from __future__ import annotations

import math
import pickle
from pathlib import Path
from typing import Any

import torch
from tensordict.nn import TensorDictModuleBase
from torch import nn

from torchrl_irl.integrity import IntegrityError
from torchrl_irl.rewards.network_spec import BUILDERS, build_reward_network

# Bounds checked before anything is built (an exported reward network has thousands to a few million parameters)
MAX_HIDDEN_WIDTH = 1 << 14  # one hidden layer's width
MAX_LAYERS = 64  # entries of any array in a network spec (hidden layers, input dims)
MAX_SIZE = 1 << 20  # any other integer of a network spec (dims, number of states, feature sizes, horizons)
MAX_PARAMETERS = 1 << 25  # parameters of the network, counted on the meta device (128 MiB in float32)
MAX_PROBE = 1 << 16  # probe transitions
MAX_KEY_DEPTH = 8  # parts of a nested key
MAX_SPEC_BYTES = 1 << 22  # reward.json and integrity.json
MAX_STATE_BYTES = 1 << 30  # reward.pt

FIX = (
    "Restore the run's reward/ directory from a copy, or rerun the recipe that wrote it (it writes <run dir>/reward/ "
    "at each checkpoint and at the end); nothing of this artefact was used."
)
#: Builders that may wrap another spec (``inner``); the others take none.
_WRAPPERS = {"CostReward"}


def json_isinstance(value: Any, types: tuple[type, ...]) -> bool:
    """``isinstance`` where a JSON ``true`` is not an integer (bool subclasses int in Python)."""
    if isinstance(value, bool):
        return bool in types
    if isinstance(value, int) and float in types:
        return True
    return isinstance(value, types)


def json_type_names(types: tuple[type, ...]) -> str:
    names = {dict: "object", list: "array", str: "string", int: "integer", float: "number", bool: "boolean"}
    return " or ".join(names.get(t, "null") for t in types)


def check_key(value: Any, where: str, file: Path) -> None:
    ok = isinstance(value, str) or (
        isinstance(value, list) and 1 <= len(value) <= MAX_KEY_DEPTH and all(isinstance(v, str) for v in value)
    )
    if not ok:
        raise IntegrityError(
            f"{file}: {where}: expected a key (a string, or an array of 1 to {MAX_KEY_DEPTH} strings), got "
            f"{value!r:.80}. {FIX}"
        )


def _check_builder_values(value: Any, where: str, file: Path, *, width: bool = False) -> None:
    """The JSON values a builder receives: plain scalars and arrays, every integer bounded (before any build)."""
    if isinstance(value, list):
        if len(value) > MAX_LAYERS:
            raise IntegrityError(f"{file}: {where}: {len(value)} entries, at most {MAX_LAYERS} accepted. {FIX}")
        for i, v in enumerate(value):
            _check_builder_values(v, f"{where}[{i}]", file, width=width)
        return
    if isinstance(value, bool) or value is None or isinstance(value, str):
        if width:
            raise IntegrityError(f"{file}: {where}: expected a layer width (integer), got {value!r:.80}. {FIX}")
        return
    if isinstance(value, int):
        limit, what = (MAX_HIDDEN_WIDTH, "layer width") if width else (MAX_SIZE, "size")
        if not (1 if width else 0) <= value <= limit:
            raise IntegrityError(
                f"{file}: {where}: {what} {value} is outside [{1 if width else 0}, {limit}] (bounded before anything "
                f"is allocated; an exported reward network is far smaller). {FIX}"
            )
        return
    if isinstance(value, float):
        if width or not math.isfinite(value):
            raise IntegrityError(f"{file}: {where}: expected a finite number here, got {value!r}. {FIX}")
        return
    raise IntegrityError(
        f"{file}: {where}: expected a JSON scalar or array, got {type(value).__name__} {value!r:.80}. {FIX}"
    )


def check_network_spec(spec: Any, where: str, file: Path, depth: int = 0) -> None:
    if not isinstance(spec, dict):
        raise IntegrityError(f"{file}: {where}: expected an object, got {json_type_names((type(spec),))}. {FIX}")
    builder = spec.get("builder")
    if builder not in BUILDERS:
        raise IntegrityError(
            f"{file}: {where}: builder {builder!r} is not one of {sorted(BUILDERS)}; the artefact was written by "
            f"another version of torchrl_irl or by hand. {FIX}"
        )
    unknown = sorted(set(spec) - {"builder", "args", "kwargs", "inner"})
    if unknown:
        raise IntegrityError(f"{file}: {where}: unknown entries {unknown}. {FIX}")
    args, kwargs = spec.get("args", []), spec.get("kwargs", {})
    if not isinstance(args, list) or not isinstance(kwargs, dict):
        raise IntegrityError(f"{file}: {where}: expected 'args' an array and 'kwargs' an object. {FIX}")
    _check_builder_values(args, f"{where}.args", file)
    for name, value in kwargs.items():
        _check_builder_values(value, f"{where}.kwargs.{name}", file, width=name.endswith("hidden_sizes"))
    if "inner" in spec:
        if builder not in _WRAPPERS or depth > 0:
            raise IntegrityError(f"{file}: {where}: builder {builder!r} takes no 'inner' network. {FIX}")
        check_network_spec(spec["inner"], f"{where}.inner", file, depth + 1)


def load_state(file: Path) -> Any:
    """``torch.load(weights_only=True)``, its every failure one error naming the file (never torch's hint)."""
    try:
        return torch.load(file, map_location="cpu", weights_only=True)
    except pickle.UnpicklingError:
        # torch's message suggests turning weights_only off, i.e. running the payload: deliberately not passed on
        raise IntegrityError(
            f"{file}: refused: it holds pickled objects other than tensors and plain containers (unpickling them "
            f"could run code; nothing in it was run). {FIX}"
        ) from None
    except (RuntimeError, EOFError, OSError, ValueError, TypeError, KeyError, IndexError, AttributeError) as err:
        first = (str(err).strip().splitlines() or [""])[0][:200]
        why = "it ends before its data does" if isinstance(err, EOFError) or not first else first
        raise IntegrityError(f"{file}: not a readable torch.save file, truncated or garbage ({why}). {FIX}") from None


def tensor_table(value: Any, where: str, file: Path) -> dict[str, torch.Tensor]:
    if not isinstance(value, dict) or not all(
        isinstance(k, str) and isinstance(v, torch.Tensor) for k, v in value.items()
    ):
        raise IntegrityError(f"{file}: {where!r}: expected a table of named tensors. {FIX}")
    return value


def check_tensors(module: nn.Module, tensors: dict[str, torch.Tensor], where: str, file: Path) -> None:
    """Same names, shapes and dtypes as ``module``'s state dict (``module`` may live on the meta device)."""
    expected = module.state_dict()
    missing, unknown = sorted(set(expected) - set(tensors)), sorted(set(tensors) - set(expected))
    if missing or unknown:
        raise IntegrityError(
            f"{file}: {where}: the network reward.json describes has tensors {missing[:5]} that reward.pt lacks, and "
            f"reward.pt has {unknown[:5]} that it does not (reward.pt from another network). {FIX}"
        )
    for name, want in expected.items():
        have = tensors[name]
        if have.shape != want.shape or have.dtype != want.dtype:
            raise IntegrityError(
                f"{file}: {where}: {name!r} is {have.dtype} {tuple(have.shape)}, the network reward.json describes "
                f"expects {want.dtype} {tuple(want.shape)} (reward.pt from another network). {FIX}"
            )


def build_checked_network(
    spec: dict[str, Any], tensors: dict[str, torch.Tensor], *, spec_file: Path, state_file: Path
) -> TensorDictModuleBase:
    """The trained network of the network spec ``spec`` (``spec_file``'s), with the state dict ``tensors``
    (``state_file``'s): built on the meta device first (no memory), its size bounded and its tensors' shapes
    checked against ``tensors``, then built for real and loaded."""
    try:
        with torch.device("meta"):
            shell = build_reward_network(spec)
    except (TypeError, ValueError, RuntimeError, KeyError) as err:
        raise IntegrityError(f"{spec_file}: network: its builder refused the arguments ({err}). {FIX}") from None
    count = sum(t.numel() for t in shell.state_dict().values())
    if count > MAX_PARAMETERS:
        raise IntegrityError(
            f"{spec_file}: network: {count:,} parameters, above the {MAX_PARAMETERS:,} an exported reward may hold "
            f"(checked before anything is allocated). {FIX}"
        )
    check_tensors(shell, tensors, "network", state_file)
    network = build_reward_network(spec)
    network.load_state_dict(tensors)
    return network.eval().requires_grad_(False)


def load_checked_stats(reward: Any, stats: dict[str, torch.Tensor], file: Path, *, strict: bool = True) -> None:
    """Load the state dict ``stats`` (``file``'s ``transform`` entry) into ``reward``; ``strict``: its names,
    shapes and dtypes checked first (:func:`check_tensors`)."""
    if strict:
        check_tensors(reward, stats, "transform", file)
    try:
        reward.load_state_dict(stats, strict=strict)
    except RuntimeError as err:
        raise IntegrityError(f"{file}: transform: {str(err).splitlines()[0]}. {FIX}") from None
