"""One environment factory for gymnasium and dm-control tasks.

``make_env("HalfCheetah-v5")`` and ``make_env("dm_control/cheetah-run")`` both return a TorchRL env with

* ``observation``: raw, unnormalised float32 observations (dm-control's dict observation is flattened in
  a fixed key order);
* ``("next", "terminated")`` and ``("next", "truncated")`` kept apart (time limits are truncations);
* optionally ``observation_norm``: the same observation standardised with *frozen* statistics, written
  beside the raw one so that experts (which act on raw observations) and learners (which read the
  normalised key) can share one env, and so that expert demonstrations can be normalised with exactly the
  same statistics (:meth:`ObsNormStats.apply`).

Changed dynamics (``make_env(id, dynamics="m=2.0")``): the same task with edited physics, registered under its
own gymnasium id by :func:`torchrl_irl.physics.dynamics_env_id` (the model editing lives in :mod:`torchrl_irl.physics`).
"""

from __future__ import annotations

import logging
import os
from dataclasses import dataclass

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

from torchrl_irl.physics import DM_CONTROL_PREFIX, dynamics_env_id

logger = logging.getLogger(__name__)

NORM_KEY = "observation_norm"

__all__ = [
    "DM_CONTROL_PREFIX",
    "NORM_KEY",
    "ObsNormStats",
    "env_horizon",
    "env_id_of",
    "episode_seed",
    "make_env",
    "parse_env_id",
]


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


def env_id_of(env: EnvBase) -> str | None:
    """The id :func:`make_env` would build ``env`` from (gymnasium id or ``dm_control/<domain>-<task>``), if known."""
    base = env.base_env if isinstance(env, TransformedEnv) else env
    name, task = getattr(base, "env_name", None), getattr(base, "task_name", None)
    if not isinstance(name, str):
        return None
    return f"{DM_CONTROL_PREFIX}{name}-{task}" if isinstance(task, str) and task else name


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
