"""Where a run's learner lives: the recipes' ``device=`` resolved once and checked, and the few moves it implies.

Every recipe takes ``device=cpu | cuda | cuda:N | auto`` (``auto``: ``cuda`` when ``torch.cuda.is_available()``,
else ``cpu``). The learner -- networks, losses, the discriminator or cost, TRPO's conjugate gradient and
Fisher-vector products, the tabular solvers -- runs on that device; envs always step on the CPU. A batch moves
to the device once per iteration (the collector's output), a policy's actions move back to the CPU for stepping,
and demonstrations are moved to the device once, after validation and normalisation on the CPU.

Random generators that drive minibatch permutations and demo sampling stay on the CPU (their streams, and so
the data order, are the same on every device); a checkpoint is saved as it is and restored with
``map_location="cpu"``, then copied into modules and optimisers wherever they live, so a GPU run resumes on a CPU
and vice versa.

Examples:
    >>> resolve_device("auto") == (torch.device("cuda") if torch.cuda.is_available() else torch.device("cpu"))
    True
    >>> resolve_device("cpu")
    device(type='cpu')
"""

from __future__ import annotations

import logging
from collections.abc import Iterable, Mapping
from typing import Any, TypeVar

import torch

logger = logging.getLogger(__name__)

__all__ = [
    "DEVICE_CHOICES",
    "DeviceMismatchError",
    "check_on_device",
    "cpu_only_device",
    "module_device",
    "resolve_device",
    "to_device",
]

#: What ``device=`` accepts (``cuda:N`` picks the N-th GPU).
DEVICE_CHOICES = ("cpu", "cuda", "cuda:N", "auto")

T = TypeVar("T")


class DeviceMismatchError(RuntimeError):
    """A tensor, parameter or buffer is not on the run's device (the message names it and both devices)."""


def resolve_device(spec: str | torch.device, *, key: str = "device") -> torch.device:
    """The device a ``device=`` value names: ``cpu``, ``cuda``, ``cuda:N`` or ``auto``.

    Args:
        spec: the config value (or a ``torch.device``).

    Keyword Args:
        key: the config key, named in errors.

    Raises:
        ValueError: an unknown value, ``cuda`` / ``cuda:N`` where CUDA is not available (the fix: ``device=cpu``
            or ``device=auto``), or a GPU index this machine does not have.
    """
    text = str(spec).strip().lower()
    if text == "auto":
        device = torch.device("cuda" if torch.cuda.is_available() else "cpu")
        logger.info("%s=auto resolved to %s", key, device)
        return device
    try:
        device = torch.device(text)
    except RuntimeError:
        device = None
    if device is None or device.type not in ("cpu", "cuda") or (device.type == "cpu" and device.index not in (None, 0)):
        raise ValueError(f"{key}: expected one of {' | '.join(DEVICE_CHOICES)}, got {spec!r}. Use {key}=auto.")
    if device.type == "cpu":
        return torch.device("cpu")
    if not torch.cuda.is_available():
        raise ValueError(
            f"{key}={spec!r}: CUDA is not available here (torch {torch.__version__}, "
            f"torch.version.cuda={torch.version.cuda}, no visible GPU). Use {key}=cpu, or {key}=auto (cuda when "
            "present, else cpu); a GPU needs a CUDA build of torch (pip install torch==<version> from the CUDA index)."
        )
    count = torch.cuda.device_count()
    if device.index is not None and device.index >= count:
        raise ValueError(f"{key}={spec!r}: this machine has {count} CUDA device(s) (cuda:0..cuda:{count - 1}).")
    return device


def cpu_only_device(spec: str | torch.device, *, who: str, key: str = "device") -> torch.device:
    """:func:`resolve_device` for a recipe whose learner runs on the CPU only (for now): ``cpu`` and ``auto`` give
    the CPU (``auto`` says so in the log), an explicit ``cuda`` is an error naming the recipe and the fix.

    Raises:
        ValueError: as :func:`resolve_device`, or a GPU asked for by name.
    """
    if str(spec).strip().lower() == "auto":
        logger.info("%s=auto: %s runs its learner on the CPU (no GPU path yet)", key, who)
        return torch.device("cpu")
    device = resolve_device(spec, key=key)
    if device.type != "cpu":
        raise ValueError(
            f"{key}={spec!r}: {who} runs its learner on the CPU only for now (no GPU path yet). Use {key}=cpu or "
            f"{key}=auto; every other recipe's learner runs on a GPU."
        )
    return device


def module_device(module: Any, default: torch.device | str = "cpu") -> torch.device:
    """The device of ``module``'s first parameter (or buffer); ``default`` for a module with neither."""
    for tensors in (getattr(module, "parameters", None), getattr(module, "buffers", None)):
        if tensors is None:
            continue
        for t in tensors():
            return t.device
    return torch.device(default)


def to_device(value: T, device: torch.device | str | None) -> T:
    """``value.to(device)``, or ``value`` itself when it or ``device`` is ``None``, or ``device`` is the CPU.

    The CPU case is left alone on purpose: a TensorDict built without a device stays without one, so that a run
    with ``device=cpu`` computes exactly what it computed before devices were configurable. A module is moved in
    place, with the tensors of its submodules' ``distribution_kwargs`` (a TorchRL ``ProbabilisticActor``'s action
    bounds, which ``Module.to`` does not see).
    """
    if value is None or device is None or torch.device(device).type == "cpu":
        return value
    if isinstance(value, torch.nn.Module):
        value.to(device)
        for sub in value.modules():
            kwargs = getattr(sub, "distribution_kwargs", None)
            if isinstance(kwargs, dict):
                for k, v in kwargs.items():
                    if isinstance(v, torch.Tensor):
                        kwargs[k] = v.to(device)
        return value
    return value.to(device)


def _tensors(name: str, value: Any) -> Iterable[tuple[str, torch.Tensor]]:
    if isinstance(value, torch.Tensor):
        yield name, value
    elif hasattr(value, "named_parameters") and hasattr(value, "named_buffers"):
        for sub, t in value.named_parameters():
            yield f"{name}.{sub}", t
        for sub, t in value.named_buffers():
            yield f"{name}.{sub}", t
    elif hasattr(value, "items") and callable(getattr(value, "keys", None)) and hasattr(value, "batch_size"):
        for key, t in value.items(include_nested=True, leaves_only=True):
            yield f"{name}[{key!r}]", t
    elif isinstance(value, Mapping):
        for key, item in value.items():
            yield from _tensors(f"{name}.{key}", item)


def check_on_device(device: torch.device | str, **things: Any) -> None:
    """Raise unless every tensor of ``things`` (modules' parameters and buffers, TensorDicts' leaves, tensors,
    mappings of those) is on ``device``.

    The trainers call it once, on their first batch: a piece left on the wrong device fails there with its name
    instead of deep inside an op (or, on a CPU-only test machine, never).

    Raises:
        DeviceMismatchError: naming the first offending tensor, its device and the expected one.
    """
    want = torch.device(device)
    for name, value in things.items():
        for path, t in _tensors(name, value):
            got = t.device
            if got.type != want.type or (want.index is not None and got.index not in (want.index, None)):
                raise DeviceMismatchError(
                    f"{path} is on {got}, the run's device is {want}: move it with .to(device) where it is built "
                    "(torchrl_irl.devices)."
                )
