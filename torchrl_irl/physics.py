"""Changed physics: the same task with edited parameters, registered under its own gymnasium id.

Pendulum-v1's pole mass ``m``, length ``l`` or gravity ``g``; a MuJoCo env's body mass (``mass:<body>=<factor>``)
or an actuator's gear (``gear:<actuator or joint>=<factor>``, ``0`` disables the joint). :func:`dynamics_env_id`
registers the edited env with gymnasium, so every collector and evaluator that makes envs by id
(:func:`torchrl_irl.envs.make_env` takes ``dynamics=`` and calls it) builds the changed env. Used by the transfer
experiments (``recipes/trpo dynamics=...``, ``recipes/reward_transfer``).
"""

from __future__ import annotations

import logging
import math
import re
from typing import Any

logger = logging.getLogger(__name__)

__all__ = ["DM_CONTROL_PREFIX", "DYNAMICS_NAMESPACE", "apply_dynamics", "dynamics_env_id", "parse_dynamics"]

DM_CONTROL_PREFIX = "dm_control/"
#: gymnasium namespace of the changed-dynamics ids :func:`dynamics_env_id` registers.
DYNAMICS_NAMESPACE = "torchrl_irl_dynamics"
_EDIT_RE = re.compile(r"^(?:(?P<kind>mass|gear):(?P<name>[\w.-]+)|(?P<attr>[A-Za-z_]\w*))=(?P<value>[^=,\s]+)$")


def parse_dynamics(dynamics: str | None) -> tuple[tuple[str, str | None, float], ...]:
    """Parse a dynamics edit string into ``((kind, name, value), ...)`` in the given order.

    The grammar is comma-separated ``key=value`` edits:

    * ``<attribute>=<value>``: set a numeric attribute of the unwrapped gymnasium env (kind ``"attr"``), e.g.
      Pendulum-v1's ``m`` (pole mass, 1.0), ``l`` (pole length, 1.0), ``g`` (gravity, 10.0);
    * ``mass:<body>=<factor>``: multiply a MuJoCo body's mass and inertia by ``factor`` (> 0) -- the same body,
      denser;
    * ``gear:<actuator or joint>=<factor>``: multiply a MuJoCo actuator's gear by ``factor`` (>= 0); ``0``
      disables the joint (the action still costs control, it no longer moves the joint).

    ``""`` or ``None``: no edit (``()``).

    Raises:
        ValueError: an edit that does not parse, a non-finite value, or a key given twice.

    Examples:
        >>> parse_dynamics("m=2.0,l=1.2")
        (('attr', 'm', 2.0), ('attr', 'l', 1.2))
        >>> parse_dynamics("mass:torso=1.5,gear:bthigh=0")
        (('mass', 'torso', 1.5), ('gear', 'bthigh', 0.0))
    """
    if not dynamics:
        return ()
    edits, seen = [], set()
    for part in (p.strip() for p in dynamics.split(",")):
        match = _EDIT_RE.match(part)
        if match is None:
            raise ValueError(
                f"dynamics: cannot parse {part!r} in {dynamics!r}; expected comma-separated edits "
                "'<attribute>=<value>' (e.g. 'm=2.0'), 'mass:<body>=<factor>' or 'gear:<actuator>=<factor>'."
            )
        kind = match["kind"] or "attr"
        name = match["name"] or match["attr"]
        try:
            value = float(match["value"])
        except ValueError:
            raise ValueError(f"dynamics: {part!r}: the value {match['value']!r} is not a number.") from None
        if not math.isfinite(value):
            raise ValueError(f"dynamics: {part!r}: expected a finite value, got {value}.")
        if kind == "mass" and value <= 0:
            raise ValueError(f"dynamics: {part!r}: a mass factor must be > 0, got {value}.")
        if kind == "gear" and value < 0:
            raise ValueError(f"dynamics: {part!r}: a gear factor must be >= 0 (0 disables the joint), got {value}.")
        if (kind, name) in seen:
            raise ValueError(f"dynamics: {kind}:{name} is edited twice in {dynamics!r}; give each edit once.")
        seen.add((kind, name))
        edits.append((kind, name, value))
    return tuple(edits)


def _mujoco_names(model: Any, obj: Any, count: int) -> list[str]:
    import mujoco

    return [mujoco.mj_id2name(model, obj, i) or f"#{i}" for i in range(count)]


def apply_dynamics(env: Any, dynamics: str | tuple) -> Any:
    """Apply :func:`parse_dynamics` edits to a gymnasium env in place (its unwrapped env / MjModel); return it.

    MuJoCo edits change ``env.unwrapped.model`` (``body_mass`` and ``body_inertia`` of the body, or the first
    column of ``actuator_gear``) and then recompute the model's derived constants (``mujoco.mj_setConst``).

    Raises:
        ValueError: an unknown attribute, body or actuator/joint (the message lists the valid names), or a MuJoCo
            edit on an env without a MuJoCo model.
    """
    edits = parse_dynamics(dynamics) if isinstance(dynamics, str) else tuple(dynamics)
    base = env.unwrapped
    env_name = type(base).__name__
    model = getattr(base, "model", None)
    for kind, name, value in edits:
        if kind == "attr":
            current = getattr(base, name, None)
            if name.startswith("_") or isinstance(current, bool) or not isinstance(current, int | float):
                numeric = sorted(
                    k
                    for k, v in vars(base).items()
                    if not k.startswith("_") and isinstance(v, int | float) and not isinstance(v, bool)
                )
                raise ValueError(
                    f"dynamics: {env_name} has no numeric attribute {name!r}; its numeric attributes are {numeric}"
                    + (". For MuJoCo envs use 'mass:<body>=<factor>' or 'gear:<actuator>=<factor>'." if model else ".")
                )
            setattr(base, name, type(current)(value) if isinstance(current, float) else value)
            continue
        import mujoco

        if model is None or not isinstance(model, mujoco.MjModel):
            raise ValueError(
                f"dynamics: {kind}:{name}=... edits a MuJoCo model, but {env_name} has none; use '<attribute>=<value>'."
            )
        if kind == "mass":
            bodies = _mujoco_names(model, mujoco.mjtObj.mjOBJ_BODY, model.nbody)
            if name not in bodies[1:]:
                raise ValueError(
                    f"dynamics: mass:{name}: {env_name} has no body {name!r}; its bodies are {bodies[1:]}."
                )
            i = bodies.index(name)
            model.body_mass[i] *= value
            model.body_inertia[i] *= value
        else:
            actuators = _mujoco_names(model, mujoco.mjtObj.mjOBJ_ACTUATOR, model.nu)
            joints = _mujoco_names(model, mujoco.mjtObj.mjOBJ_JOINT, model.njnt)
            by_joint = {
                joints[model.actuator_trnid[a, 0]]: a
                for a in range(model.nu)
                if model.actuator_trntype[a] == mujoco.mjtTrn.mjTRN_JOINT
            }
            if name in actuators:
                a = actuators.index(name)
            elif name in by_joint:
                a = by_joint[name]
            else:
                raise ValueError(
                    f"dynamics: gear:{name}: {env_name} has no actuator or actuated joint {name!r}; its actuators are "
                    f"{actuators}, their joints {sorted(by_joint)}."
                )
            model.actuator_gear[a, 0] *= value
        mujoco.mj_setConst(model, base.data)
    return env


def _make_changed(base_id: str, dynamics: str, **kwargs: Any) -> Any:
    """gymnasium entry point of a :func:`dynamics_env_id` id: the base id's env (no wrappers), edited."""
    import gymnasium as gym

    spec = gym.spec(base_id)
    creator = gym.envs.registration.load_env_creator(spec.entry_point) if isinstance(spec.entry_point, str) else None
    env = (creator or spec.entry_point)(**{**spec.kwargs, **kwargs})
    return apply_dynamics(env, dynamics)


def dynamics_env_id(env_id: str, dynamics: str | None) -> str:
    """The gymnasium id of ``env_id`` with ``dynamics`` edits (:func:`parse_dynamics`), registered in this process.

    ``dynamics`` empty or ``None``: ``env_id`` itself, untouched (the default env, bitwise). Otherwise the edits are
    validated on a freshly built env (an unknown attribute, body or joint raises, listing the valid names) and
    ``"torchrl_irl_dynamics/<name>-<edits>-v<version>"`` is registered with the base id's entry point, time limit
    and kwargs, so ``gym.make``, :func:`make_env`, the lean collector and the evaluators all build the changed env
    from its id. The registration lives in this process only: collectors that start worker processes
    (``multisync``, ``ray``) do not know the id.

    Raises:
        ValueError: a dm-control id (not supported), an id gymnasium does not know, or a bad edit.

    Examples:
        >>> import gymnasium as gym
        >>> heavy = dynamics_env_id("Pendulum-v1", "m=2.0")
        >>> heavy, gym.make(heavy).unwrapped.m
        ('torchrl_irl_dynamics/Pendulum-m_2.0-v1', 2.0)
        >>> dynamics_env_id("Pendulum-v1", "")
        'Pendulum-v1'
    """
    edits = parse_dynamics(dynamics)
    if not edits:
        return env_id
    if env_id.startswith(DM_CONTROL_PREFIX):
        raise ValueError(
            f"dynamics: edits apply to gymnasium envs (Pendulum-v1, MuJoCo ids), not {env_id!r}; use dynamics=''."
        )
    import gymnasium as gym

    try:
        spec = gym.spec(env_id)
    except gym.error.Error as err:
        raise ValueError(f"dynamics: gymnasium does not know {env_id!r} ({err}).") from err
    canonical = ",".join(f"{k}:{n}={v!r}" if k != "attr" else f"{n}={v!r}" for k, n, v in edits)
    slug = canonical.replace("=", "_").replace(",", "__").replace(":", ".")  # gymnasium id characters only
    new_id = f"{DYNAMICS_NAMESPACE}/{spec.name}-{slug}" + (f"-v{spec.version}" if spec.version is not None else "")
    if new_id not in gym.registry:
        apply_dynamics(_make_changed(env_id, ""), edits)  # validate once, on a throwaway env: errors name the edit
        gym.register(
            id=new_id,
            entry_point=_make_changed,
            max_episode_steps=spec.max_episode_steps,
            reward_threshold=spec.reward_threshold,
            nondeterministic=spec.nondeterministic,
            order_enforce=spec.order_enforce,
            disable_env_checker=spec.disable_env_checker,
            kwargs={"base_id": env_id, "dynamics": canonical},
        )
        logger.info("registered %s: %s with dynamics %s", new_id, env_id, canonical)
    return new_id
