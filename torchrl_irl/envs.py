"""One environment factory for gymnasium and dm-control tasks.

``make_env("HalfCheetah-v5")`` and ``make_env("dm_control/cheetah-run")`` both return a TorchRL env with

* ``observation``: raw, unnormalised float32 observations (dm-control's dict observation is flattened in
  a fixed key order);
* ``("next", "terminated")`` and ``("next", "truncated")`` kept apart (time limits are truncations);
* optionally ``observation_norm``: the same observation standardised with *frozen* statistics, written
  beside the raw one so that experts (which act on raw observations) and learners (which read the
  normalised key) can share one env, and so that expert demonstrations can be normalised with exactly the
  same statistics (:meth:`ObsNormStats.apply`).

Changed dynamics (``make_env(id, dynamics="m=2.0")``, :func:`dynamics_env_id`): the same task with edited physics
-- Pendulum-v1's pole mass ``m``, length ``l`` or gravity ``g``; a MuJoCo env's body mass (``mass:<body>=<factor>``)
or an actuator's gear (``gear:<actuator or joint>=<factor>``, ``0`` disables the joint). The edited env is
registered with gymnasium under its own id, so every collector and evaluator that makes envs by id builds it.
"""

from __future__ import annotations

import logging
import math
import os
import re
from dataclasses import dataclass
from typing import Any

import numpy as np
import torch
from tensordict import TensorDictBase
from torchrl.envs import (
    CatTensors,
    DoubleToFloat,
    EnvBase,
    InitTracker,
    ObservationNorm,
    RewardSum,
    StepCounter,
    TransformedEnv,
)

logger = logging.getLogger(__name__)

DM_CONTROL_PREFIX = "dm_control/"
NORM_KEY = "observation_norm"

__all__ = [
    "DM_CONTROL_PREFIX",
    "DYNAMICS_NAMESPACE",
    "NORM_KEY",
    "ObsNormStats",
    "apply_dynamics",
    "dynamics_env_id",
    "env_horizon",
    "episode_seed",
    "make_env",
    "parse_dynamics",
    "parse_env_id",
]

#: gymnasium namespace of the changed-dynamics ids :func:`dynamics_env_id` registers.
DYNAMICS_NAMESPACE = "torchrl_irl_dynamics"
_EDIT_RE = re.compile(r"^(?:(?P<kind>mass|gear):(?P<name>[\w.-]+)|(?P<attr>[A-Za-z_]\w*))=(?P<value>[^=,\s]+)$")


def parse_env_id(env_id: str) -> tuple[str, str | None]:
    """Split an env id into ``("gym", id)`` or ``("dm_control", "domain-task")``.

    Raises:
        ValueError: if a dm-control id does not have the form ``dm_control/<domain>-<task>``.
    """
    if env_id.startswith(DM_CONTROL_PREFIX):
        rest = env_id[len(DM_CONTROL_PREFIX) :]
        if "-" not in rest:
            raise ValueError(
                f"env: expected 'dm_control/<domain>-<task>' (e.g. 'dm_control/cheetah-run'), got {env_id!r}."
            )
        return "dm_control", rest
    return "gym", None


@dataclass
class ObsNormStats:
    """Frozen observation statistics shared by every network that reads observations.

    ``normalised = (observation - loc) / scale``. Build it from expert demos with
    :meth:`from_observations` and give the *same* object to :func:`make_env` and to the demo loader.
    """

    loc: torch.Tensor
    scale: torch.Tensor

    @classmethod
    def from_observations(cls, observations: torch.Tensor, *, min_scale: float = 1e-2) -> ObsNormStats:
        if observations.ndim != 2 or observations.shape[0] < 2:
            raise ValueError(
                "observations: expected a [N>=2, obs_dim] tensor to compute statistics, "
                f"got shape {tuple(observations.shape)}."
            )
        obs = observations.to(torch.float32)
        return cls(loc=obs.mean(0), scale=obs.std(0).clamp_min(min_scale))

    def state_dict(self) -> dict[str, torch.Tensor]:
        return {"loc": self.loc.clone(), "scale": self.scale.clone()}

    def load_state_dict(self, state: dict[str, torch.Tensor]) -> None:
        self.loc = state["loc"].clone()
        self.scale = state["scale"].clone()

    @classmethod
    def from_state_dict(cls, state: dict[str, torch.Tensor]) -> ObsNormStats:
        return cls(loc=state["loc"].clone(), scale=state["scale"].clone())

    def transform(self, in_key: str = "observation", out_key: str = NORM_KEY) -> ObservationNorm:
        """A TorchRL :class:`~torchrl.envs.ObservationNorm` holding these (frozen) statistics."""
        return ObservationNorm(
            loc=self.loc.clone(), scale=self.scale.clone(), in_keys=[in_key], out_keys=[out_key], standard_normal=True
        )

    def apply(self, td: TensorDictBase, in_key: str = "observation", out_key: str = NORM_KEY) -> TensorDictBase:
        """Write the normalised observation (root and ``"next"``) into ``td`` in place and return it."""
        for prefix in ((), ("next",)):
            key = (*prefix, in_key)
            if key in td.keys(include_nested=True):
                td.set((*prefix, out_key), (td.get(key) - self.loc) / self.scale)
        return td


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
    if parse_env_id(env_id)[0] != "gym":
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


def _base_env(env_id: str, *, device: str | torch.device, from_pixels: bool) -> EnvBase:
    kind, rest = parse_env_id(env_id)
    if kind == "dm_control":
        from torchrl.envs import DMControlEnv

        domain, task = rest.split("-", 1)
        base = DMControlEnv(domain, task, device=device, from_pixels=from_pixels, pixels_only=False)
        obs_keys = sorted(
            k for k in base.observation_spec.keys() if k != "pixels" and base.observation_spec[k].shape != ()
        )
        scalar_keys = sorted(
            k for k in base.observation_spec.keys() if k != "pixels" and base.observation_spec[k].shape == ()
        )
        env = TransformedEnv(base)
        if scalar_keys:
            from torchrl.envs import UnsqueezeTransform

            env.append_transform(UnsqueezeTransform(dim=-1, in_keys=scalar_keys))
            obs_keys = sorted(obs_keys + scalar_keys)
        env.append_transform(CatTensors(in_keys=obs_keys, out_key="observation", del_keys=True))
        return env
    from torchrl.envs import GymEnv

    try:
        base = GymEnv(env_id, device=device, from_pixels=from_pixels, pixels_only=False)
    except Exception as err:  # gymnasium raises several types for unknown ids
        raise ValueError(
            f"env: could not make {env_id!r} ({type(err).__name__}: {err}). Use a gymnasium id such as "
            "'HalfCheetah-v5' or a dm-control id such as 'dm_control/cheetah-run'."
        ) from err
    return TransformedEnv(base)


def make_env(
    env_id: str,
    *,
    seed: int | None = None,
    device: str | torch.device = "cpu",
    obs_norm: ObsNormStats | None = None,
    from_pixels: bool = False,
    reward_sum: bool = True,
    step_counter: bool = True,
    dynamics: str | None = None,
) -> TransformedEnv:
    """Make a TorchRL env by id, with float32 observations and terminated/truncated kept apart.

    Args:
        env_id: a gymnasium id (``"Pendulum-v1"``, ``"HalfCheetah-v5"``) or ``"dm_control/<domain>-<task>"``.

    Keyword Args:
        seed: seeds the env (and nothing else).
        device: device of the env's tensors.
        obs_norm: frozen statistics; when given, ``observation_norm`` is written beside ``observation``.
        from_pixels: also render ``pixels`` (for videos; needs ``MUJOCO_GL=egl|osmesa`` on a headless machine).
        reward_sum: track ``episode_reward`` (the env's return, for logging and evaluation).
        step_counter: track ``step_count`` (episode length).
        dynamics: changed physics, e.g. ``"m=2.0"`` (Pendulum-v1's pole twice as heavy) or
            ``"mass:torso=1.5,gear:bfoot=0"`` (MuJoCo): see :func:`parse_dynamics`. The env is made from the id
            :func:`dynamics_env_id` registers. ``None`` / ``""``: the env as registered.

    Examples:
        >>> from torchrl.envs.utils import check_env_specs
        >>> env = make_env("Pendulum-v1", seed=0)
        >>> check_env_specs(env)
        >>> make_env("Pendulum-v1", dynamics="m=2.0,l=1.2").base_env._env.unwrapped.m
        2.0
    """
    env_id = dynamics_env_id(env_id, dynamics)
    if from_pixels and "MUJOCO_GL" not in os.environ:
        os.environ["MUJOCO_GL"] = "osmesa"
    env = _base_env(env_id, device=device, from_pixels=from_pixels)
    # Raw observations are float64 in gymnasium's MuJoCo envs: store float32 (lossless enough, half the size).
    env.append_transform(DoubleToFloat())
    if step_counter:
        env.append_transform(StepCounter())
    if reward_sum:
        env.append_transform(RewardSum())
    # ``is_init`` marks each episode's first step: TorchRL's Collector asks for it from every module policy (and
    # appends it itself from torchrl 0.16); having it here keeps a plain ``Collector(env, actor)`` silent.
    env.append_transform(InitTracker())
    if obs_norm is not None:
        env.append_transform(obs_norm.transform())
    if seed is not None:
        env.set_seed(seed)
    return env


def episode_seed(seed: int, episode: int) -> int:
    """The reset seed of episode ``episode`` of a run seeded ``seed``: independent per (run seed, episode index).

    Runs with seeds 0 and 1 never share an episode. The lean collector and ``BatchedEvaluator`` seed their
    episodes with it.
    """
    return int(np.random.SeedSequence([int(seed), int(episode)]).generate_state(1)[0])


def env_horizon(env_id: str, horizon: int | None = None) -> int:
    """The trajectory horizon ``H``: ``horizon`` if given, else the env's time limit.

    Raises:
        ValueError: ``horizon`` exceeds the env's time limit (episodes would be truncated before ``H``), or the
            env has no registered limit and ``horizon`` is not given.
    """
    limit = None
    if parse_env_id(env_id)[0] == "gym":
        import gymnasium as gym

        limit = gym.spec(env_id).max_episode_steps
    else:
        limit = 1000  # dm-control's default 1000-step episodes
    if horizon is None:
        if limit is None:
            raise ValueError(f"horizon: {env_id!r} has no registered time limit; set horizon=<steps>.")
        return int(limit)
    if horizon < 1:
        raise ValueError(f"horizon: expected a positive number of steps or null (the env's time limit), got {horizon}.")
    if limit is not None and horizon > limit:
        raise ValueError(
            f"horizon: {horizon} exceeds the time limit of {env_id!r} ({limit} steps); every episode would be "
            f"truncated before the horizon. Use horizon <= {limit} or null."
        )
    return int(horizon)
