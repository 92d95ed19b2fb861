"""Validation of demonstration sets: every bad input gets an error naming the key, expected vs actual, and the fix.

Structural checks (no env needed) run whenever demos are loaded; :func:`validate_demos` with ``env=`` (or a
spec summary) also checks observation shapes, action type and bounds against the env the learner will act in.
"""

from __future__ import annotations

import logging
from typing import Any

import gymnasium
import torch
from tensordict import TensorDictBase

from torchrl_irl.data.convert import to_demos, warn_cast_once
from torchrl_irl.data.keys import EPISODE_KEY, STEP_KEY
from torchrl_irl.envs import env_horizon
from torchrl_irl.networks import is_discrete

logger = logging.getLogger(__name__)

__all__ = [
    "DemoValidationError",
    "check_batch_size",
    "check_demo_env",
    "check_episode_structure",
    "infer_truncation",
    "spec_summary",
    "time_limit",
    "validate_demos",
]

_REQUIRED = (
    "observation",
    "action",
    EPISODE_KEY,
    ("next", "observation"),
    ("next", "done"),
    ("next", "terminated"),
    ("next", "truncated"),
)


class DemoValidationError(ValueError):
    """A demonstration set that cannot be used as it is (the message says why and how to fix it)."""


def _fmt(key) -> str:
    return repr(key) if isinstance(key, str) else repr(tuple(key))


def _lossless_float32(x: torch.Tensor) -> bool:
    if x.dtype == torch.float32:
        return True
    if x.dtype in (torch.float16, torch.bfloat16, torch.bool, torch.uint8, torch.int8, torch.int16):
        return True
    if x.is_floating_point() or x.dtype in (torch.int32, torch.int64):
        y = x.to(torch.float32)
        return bool(torch.equal(y.to(x.dtype), x)) if x.numel() else True
    return False


def spec_summary(env) -> dict[str, Any]:
    """A JSON summary of an env's observation and action specs (stored with experts and demos)."""
    action_spec = env.action_spec
    out: dict[str, Any] = {
        "observation_shape": list(env.observation_spec["observation"].shape),
        "action_shape": list(action_spec.shape),
        "action_dtype": str(action_spec.dtype).replace("torch.", ""),
        "discrete": bool(is_discrete(action_spec)),
        "action_spec": type(action_spec).__name__,
    }
    if out["discrete"]:
        out["num_actions"] = int(action_spec.space.n)
    else:
        out["action_low"] = action_spec.space.low.tolist()
        out["action_high"] = action_spec.space.high.tolist()
    return out


def infer_truncation(demos: TensorDictBase, max_episode_steps: int) -> TensorDictBase:
    """Add a missing ``("next","truncated")`` flag from the env's time limit, and record that it was inferred.

    A transition is truncated when it ends its episode at step ``max_episode_steps - 1`` without terminating.
    """
    if ("next", "truncated") in demos.keys(include_nested=True):
        return demos
    step = demos.get(STEP_KEY) if STEP_KEY in demos.keys() else None
    if step is None:
        raise DemoValidationError(
            f"demos: cannot infer ('next','truncated') without the {STEP_KEY!r} key; "
            "re-collect the demos with torchrl_irl.data.collect_demos."
        )
    term = demos.get(("next", "terminated")).reshape(-1)
    trunc = (step.reshape(-1) == max_episode_steps - 1) & ~term
    demos.set(("next", "truncated"), trunc.reshape(demos.get(("next", "terminated")).shape))
    demos.set(("next", "done"), demos.get(("next", "terminated")) | demos.get(("next", "truncated")))
    logger.warning("demos: ('next','truncated') inferred from max_episode_steps=%d", max_episode_steps)
    return demos


def check_batch_size(demos: TensorDictBase, batch_size: int, *, key: str = "demo_batch_size") -> None:
    """Refuse a batch size larger than the number of demonstration transitions."""
    if batch_size > demos.shape[0]:
        raise DemoValidationError(
            f"{key}: {batch_size} is larger than the demonstration set ({demos.shape[0]} transitions). "
            f"Use {key}<={demos.shape[0]} or more demonstrations (num_demos=)."
        )


def validate_demos(
    demos: TensorDictBase,
    *,
    env: Any | None = None,
    spec: dict[str, Any] | None = None,
    source: str = "demos",
    batch_size: int | None = None,
    batch_key: str = "demo_batch_size",
    max_out_of_bounds_fraction: float = 0.01,
    bound_tolerance: float = 1e-5,
    max_episode_steps: int | None = None,
    complete_episodes: bool = True,
) -> TensorDictBase:
    """Check a TED demonstration set and return it (cast or clamped where that is safe).

    Why it is long: one check per bad input, in the order the data is read, each with its own message and fix.

    The input is never modified: a lossless dtype cast (warned once per key and dtype) or an action clamp
    (warned) is made on a shallow copy, which is returned -- use the return value.

    Args:
        demos: the demonstration TensorDict: a flat set with ``episode`` ids (batch size ``[N]``), or a TorchRL
            rollout / collector batch without them (``[T]`` or ``[B, T]``), converted with
            :func:`~torchrl_irl.data.demos.to_demos` (episodes from ``("next","done")``).

    Keyword Args:
        env: a TorchRL env the demos will be used with; its observation and action specs are checked.
        spec: alternatively a spec summary (:func:`torchrl_irl.data.experts.spec_summary`).
        source: a name for the set (a path) used in error messages.
        batch_size: if given, the set must hold at least this many transitions.
        max_out_of_bounds_fraction: actions outside the action bounds (beyond ``bound_tolerance``) are
            clamped with a warning when they are at most this fraction of all actions; above it, an error.
        max_episode_steps: the env's time limit; a longer episode is an error (see
            :func:`check_episode_structure`, which also runs without it).
        complete_episodes: each episode must end with ``done``. ``False`` for a subsample
            (:func:`~torchrl_irl.data.subsample`) of a set already validated whole: its last step may be dropped.

    Raises:
        DemoValidationError: a :class:`ValueError` naming the key, the expected and actual values and the fix.
    """
    if env is not None:
        spec = spec_summary(env)
    if demos.batch_dims == 0:
        raise DemoValidationError(
            f"{source}: expected a batch of transitions ([N] with episode ids, or a rollout [T] / [B, T]), got "
            "batch size []."
        )
    if demos.numel() == 0:
        raise DemoValidationError(
            f"{source}: the demonstration set is empty (0 transitions, 0 episodes). "
            "Collect demos with torchrl_irl.data.collect_demos or check the path."
        )
    if demos.batch_dims != 1 or EPISODE_KEY not in demos.keys():
        # a TorchRL rollout or collector batch: episode ids from done (whole episodes only, else the fix)
        try:
            demos = to_demos(demos, source=source, cast_observations=False)
        except ValueError as err:
            raise DemoValidationError(str(err)) from err
    demos = demos.copy()  # casts and clamps below go to a shallow copy, never into the caller's TensorDict
    if demos.shape[0] == 0:
        raise DemoValidationError(
            f"{source}: the demonstration set is empty (0 transitions, 0 episodes). "
            "Collect demos with torchrl_irl.data.collect_demos or check the path."
        )
    keys = set(demos.keys(include_nested=True, leaves_only=True))
    if ("next", "truncated") not in keys and ("next", "terminated") in keys:
        raise DemoValidationError(
            f"{source}: key ('next', 'truncated') is missing (expected a bool [N, 1] time-limit flag, "
            "kept apart from ('next', 'terminated')). Add it with "
            "torchrl_irl.data.validate.infer_truncation(demos, max_episode_steps) or re-collect the demos."
        )
    for key in _REQUIRED:
        if key not in keys:
            raise DemoValidationError(
                f"{source}: required key {_fmt(key)} is missing (have {sorted(map(str, keys))}). "
                "Demos must be TED TensorDicts as written by torchrl_irl.data.collect_demos."
            )
    # dtypes: observations must be representable in float32 without loss.
    for key in ("observation", ("next", "observation")):
        x = demos.get(key)
        if not (x.is_floating_point() or x.dtype in (torch.int32, torch.int64, torch.uint8, torch.bool)):
            raise DemoValidationError(f"{source}: key {_fmt(key)} has dtype {x.dtype}; expected float32.")
        if x.dtype != torch.float32:
            if not _lossless_float32(x):
                raise DemoValidationError(
                    f"{source}: key {_fmt(key)} has dtype {x.dtype}, expected float32, and the cast would lose "
                    "precision. Convert explicitly with torchrl_irl.data.to_demos(demos) (casts to float32, the "
                    "dtype of make_env's observations, and reports the rounding error), or store observations "
                    "as float32 when collecting."
                )
            warn_cast_once(_fmt(key), x.dtype, " (lossless)")
            demos.set(key, x.to(torch.float32))
    for key in ("done", "terminated", "truncated"):
        x = demos.get(("next", key))
        if x.dtype != torch.bool:
            raise DemoValidationError(f"{source}: key ('next', {key!r}) has dtype {x.dtype}; expected torch.bool.")
    # finiteness
    for key in ("observation", ("next", "observation"), "action"):
        x = demos.get(key)
        if x.is_floating_point():
            bad = ~torch.isfinite(x)
            if bad.any():
                first = int(bad.reshape(x.shape[0], -1).any(-1).nonzero()[0])
                raise DemoValidationError(
                    f"{source}: key {_fmt(key)} holds {int(bad.sum())} NaN/inf values (first at transition "
                    f"{first}). Drop those episodes (e.g. demos[~mask]) or fix the collection."
                )
    # episodes: each must end with done.
    ep = demos.get(EPISODE_KEY).reshape(-1)
    done = demos.get(("next", "done")).reshape(-1)
    last = torch.ones_like(done)
    last[:-1] = ep[1:] != ep[:-1]
    unfinished = last & ~done
    if complete_episodes and unfinished.any():
        idx = int(unfinished.nonzero()[0])
        raise DemoValidationError(
            f"{source}: episode {int(ep[idx])} ends at transition {idx} without ('next','done') set: episodes "
            "must be complete (terminated or truncated). Keep whole episodes only."
        )
    check_episode_structure(demos, source=source, max_episode_steps=max_episode_steps)
    if spec is not None:
        _check_against_spec(demos, spec, source, max_out_of_bounds_fraction, bound_tolerance)
        _check_action_dtype(demos, spec, source)
    if batch_size is not None:
        check_batch_size(demos, batch_size, key=batch_key)
    return demos


def _check_against_spec(demos, spec, source, max_frac, tol) -> None:
    # action type first: a discrete/continuous mismatch must be reported before anything else
    action = demos.get("action")
    demos_discrete = not action.is_floating_point()
    if demos_discrete != bool(spec["discrete"]):
        want = "discrete (integer or one-hot)" if spec["discrete"] else "continuous (float)"
        raise DemoValidationError(
            f"{source}: key 'action' is {'discrete' if demos_discrete else 'continuous'} ({action.dtype}), "
            f"the env's actions are {want}. Use demos collected in this env."
        )
    obs_shape = list(spec["observation_shape"])
    for key in ("observation", ("next", "observation")):
        actual = list(demos.get(key).shape[1:])
        if actual != obs_shape:
            raise DemoValidationError(
                f"{source}: key {_fmt(key)} has per-step shape {actual}, the env expects {obs_shape}. "
                "These demos were made for another env (or another observation layout)."
            )
    actual = list(action.shape[1:])
    if actual != list(spec["action_shape"]):
        raise DemoValidationError(
            f"{source}: key 'action' has per-step shape {actual}, the env expects {list(spec['action_shape'])}."
        )
    if spec["discrete"]:
        n = int(spec["num_actions"])
        if spec.get("action_spec") == "OneHot":
            ok = ((action == 0) | (action == 1)).all() and (action.sum(-1) == 1).all()
            if not ok:
                raise DemoValidationError(
                    f"{source}: key 'action' must be one-hot over {n} actions (a single 1 per row)."
                )
        elif (action < 0).any() or (action >= n).any():
            raise DemoValidationError(
                f"{source}: key 'action' holds indices outside [0, {n}) "
                f"(min {int(action.min())}, max {int(action.max())})."
            )
        return
    low = torch.as_tensor(spec["action_low"], dtype=action.dtype)
    high = torch.as_tensor(spec["action_high"], dtype=action.dtype)
    outside = (action < low - tol) | (action > high + tol)
    n_out = int(outside.any(-1).sum()) if action.ndim > 1 else int(outside.sum())
    if n_out:
        frac = n_out / action.shape[0]
        msg = (
            f"{source}: key 'action' has {n_out} of {action.shape[0]} actions ({frac:.2%}) outside the bounds "
            f"[{low.tolist()}, {high.tolist()}]"
        )
        if frac > max_frac:
            raise DemoValidationError(
                msg + f", more than max_out_of_bounds_fraction={max_frac}. Check the action scaling of the demos "
                "(they must be in the env's own action units)."
            )
        logger.warning("%s; clamping them to the bounds.", msg)
        demos.set("action", action.clamp(low, high))


def check_episode_structure(
    demos: TensorDictBase, *, source: str = "demos", max_episode_steps: int | None = None
) -> None:
    """One rule for every learner: episodes are contiguous runs of one ``episode`` id, ``done`` only on their
    last transition, ``done == terminated | truncated``, ``step`` counting 0, 1, ... and no episode longer
    than the env's time limit ``max_episode_steps``.

    Raises:
        DemoValidationError: naming the episode, the transition index, what was expected and found.
    """
    ep = demos.get(EPISODE_KEY).reshape(-1)
    n = ep.numel()
    done = demos.get(("next", "done")).reshape(-1)
    term = demos.get(("next", "terminated")).reshape(-1)
    trunc = demos.get(("next", "truncated")).reshape(-1)
    bad = done != (term | trunc)
    if bad.any():
        i = int(bad.nonzero()[0])
        raise DemoValidationError(
            f"{source}: transition {i}: ('next','done')={bool(done[i])} but terminated={bool(term[i])}, "
            f"truncated={bool(trunc[i])}; done must be terminated | truncated. Re-derive done from the two flags."
        )
    starts = torch.ones(n, dtype=torch.bool)
    starts[1:] = ep[1:] != ep[:-1]
    if int(starts.sum()) != int(torch.unique(ep).numel()):
        seen: set[int] = set()
        for i in starts.nonzero().reshape(-1).tolist():
            e = int(ep[i])
            if e in seen:
                raise DemoValidationError(
                    f"{source}: episode {e} resumes at transition {i} after other episodes; each episode's "
                    "transitions must be contiguous, in order. Sort the set by (episode, step)."
                )
            seen.add(e)
    last = torch.ones(n, dtype=torch.bool)
    last[:-1] = starts[1:]
    mid = done & ~last
    if mid.any():
        i = int(mid.nonzero()[0])
        raise DemoValidationError(
            f"{source}: episode {int(ep[i])} has ('next','done') set at transition {i}, before its last step: an "
            "episode ends at its first done. Split it into separate episode ids (or fix the flags)."
        )
    start_idx = starts.nonzero().reshape(-1)
    lengths = torch.diff(torch.cat([start_idx, torch.tensor([n])]))
    if STEP_KEY in demos.keys():
        # strictly increasing inside each episode from >= 0 (a subsampled set keeps every k-th step)
        step = demos.get(STEP_KEY).reshape(-1)
        wrong = step < 0
        wrong[1:] |= ~starts[1:] & (step[1:] <= step[:-1])
        if wrong.any():
            i = int(wrong.nonzero()[0])
            raise DemoValidationError(
                f"{source}: transition {i} (episode {int(ep[i])}) has {STEP_KEY!r}={int(step[i])}, not after the "
                f"previous step of its episode: steps count 0, 1, ... in order. Sort by (episode, step)."
            )
        lengths = step[torch.cat([start_idx[1:] - 1, torch.tensor([n - 1])])] + 1  # the last stored step + 1
    if max_episode_steps is not None and lengths.numel() and int(lengths.max()) > max_episode_steps:
        j = int(lengths.argmax())
        raise DemoValidationError(
            f"{source}: episode {int(ep[start_idx[j]])} has {int(lengths[j])} steps, more than the env's time limit "
            f"of {max_episode_steps}: these demos were not recorded in this env (or without its time limit). "
            "Use demos recorded in the env the learner acts in."
        )


def check_demo_env(stored: dict[str, Any] | None, env_id: str, spec: dict[str, Any] | None, *, source: str) -> None:
    """The env id and spec stored with a demo set (``demo_spec.json``) must be the ones the learner uses.

    Args:
        stored: the stored spec (``None``: nothing stored, nothing to compare).
        env_id: the env the demos are loaded for.
        spec: the spec they must match (the env's, or the expert's metadata), or ``None``.

    Raises:
        DemoValidationError: naming the file, both env ids or both specs.
    """
    if stored is None:
        return
    if stored.get("env_id") not in (None, env_id):
        raise DemoValidationError(
            f"{source}: the demos were recorded in env {stored['env_id']!r}, loaded for env {env_id!r}. Use the "
            f"demos of {env_id!r} (recipes/expert/train.py env={env_id} exports them)."
        )
    if spec is None:
        return
    for key in ("observation_shape", "action_shape", "discrete", "action_low", "action_high", "num_actions"):
        if key in stored and key in spec and stored[key] != spec[key]:
            raise DemoValidationError(
                f"{source}: stored spec {key}={stored[key]} differs from the env's {key}={spec[key]} ({env_id!r}); "
                "the demos were made for another env. Use demos recorded in this env."
            )


def _check_action_dtype(demos: TensorDictBase, spec: dict[str, Any], source: str) -> None:
    """Actions take the env's dtype: cast when lossless, else an error (the rule of RELIABILITY.md)."""
    want = getattr(torch, str(spec.get("action_dtype", "float32")), None)
    action = demos.get("action")
    if want is None or action.dtype == want:
        return
    cast = action.to(want)
    if not torch.equal(cast.to(action.dtype), action):
        raise DemoValidationError(
            f"{source}: key 'action' has dtype {action.dtype}, the env's actions are {want}, and the cast would lose "
            f"precision. Store actions as {want} (the env's action spec dtype) when collecting."
        )
    logger.info("%s: key 'action' cast from %s to the env's %s (lossless).", source, action.dtype, want)
    demos.set("action", cast)


def time_limit(env_id: str) -> int | None:
    """The env's registered time limit (dm-control: 1000), or ``None`` when it has none or is not registered."""
    try:
        return env_horizon(env_id)
    except (ValueError, gymnasium.error.Error):
        return None
