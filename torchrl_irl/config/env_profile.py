"""The env's profile for env-aware defaults: one cheap, deterministic probe of a task before training and before
torch loads (:func:`profile_env`): its family, horizon, observation and action sizes, discrete or continuous, and
whether episodes terminate (from the env's spec, else a seeded random-policy probe).

:mod:`torchrl_irl.config.env_defaults` derives each recipe's task-dependent defaults from it (and re-exports it).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import cache
from typing import Any

from torchrl_irl.config.core import ConfigError

__all__ = ["DM_CONTROL_HORIZON", "DM_CONTROL_PREFIX", "PROBE_STEPS", "REFERENCE", "EnvProfile", "profile_env"]

#: Steps of the seeded random-policy probe that looks for terminations (over as many episodes as fit).
PROBE_STEPS = 300
#: dm-control suite tasks run 1000 control steps (``torchrl_irl.envs.env_horizon`` uses the same number).
DM_CONTROL_HORIZON = 1000
DM_CONTROL_PREFIX = "dm_control/"  # = torchrl_irl.physics.DM_CONTROL_PREFIX (config sits below physics; a test checks)


@dataclass(frozen=True)
class EnvProfile:
    """What the rules read about a task (:func:`profile_env`)."""

    env_id: str
    family: str  # gymnasium-classic | gymnasium-mujoco | gymnasium | dm_control
    horizon: int | None  # the time limit (None: the env has none)
    obs_dim: int
    action_dim: int  # continuous: the action's size; discrete: 1 (one choice per step)
    discrete: bool
    num_actions: int | None  # discrete: the number of actions
    terminates: bool
    termination_evidence: str  # why ``terminates`` is what it is

    def describe(self) -> str:
        acts = f"{self.num_actions} discrete actions" if self.discrete else f"{self.action_dim}-d continuous actions"
        h = "no time limit" if self.horizon is None else f"horizon {self.horizon}"
        t = "can terminate" if self.terminates else "never terminates"
        return f"{self.env_id}: {self.family}, {h}, {self.obs_dim}-d observations, {acts}, {t} ({self.termination_evidence})"


#: The task the recipes' declared defaults are tuned on; every rule gives the declared default there.
REFERENCE = EnvProfile("Pendulum-v1", "gymnasium-classic", 200, 3, 1, False, None, False, "reference")


def _flat_size(shape: tuple[int, ...]) -> int:
    return int(math.prod(shape)) if shape else 1


def _gym_profile(env_id: str, probe_steps: int) -> EnvProfile | None:
    import gymnasium as gym

    try:
        spec = gym.spec(env_id)
    except gym.error.Error:
        return None  # not a gymnasium id (the library's own envs): nothing to derive from
    entry = spec.entry_point if isinstance(spec.entry_point, str) else ""
    family = (
        "gymnasium-mujoco"
        if ".mujoco" in entry
        else "gymnasium-classic"
        if ".classic_control" in entry
        else "gymnasium"
    )
    env = gym.make(env_id)
    try:
        obs_space, act_space = env.observation_space, env.action_space
        obs_dim = int(gym.spaces.flatdim(obs_space))
        discrete = isinstance(act_space, gym.spaces.Discrete)
        num_actions = int(act_space.n) if discrete else None
        action_dim = 1 if discrete else _flat_size(act_space.shape)
        flag = getattr(env.unwrapped, "_terminate_when_unhealthy", None)
        if flag is True:
            terminates, evidence = True, "terminate_when_unhealthy=True"
        else:
            terminates, evidence = _gym_probe(env, probe_steps)
    finally:
        env.close()
    return EnvProfile(env_id, family, spec.max_episode_steps, obs_dim, action_dim, discrete, num_actions,
                      terminates, evidence)  # fmt: skip


def _gym_probe(env: Any, steps: int) -> tuple[bool, str]:
    env.action_space.seed(0)
    env.reset(seed=0)
    for t in range(steps):
        _, _, terminated, truncated, _ = env.step(env.action_space.sample())
        if terminated:
            return True, f"a random policy's episode terminated at probe step {t + 1} (seed 0)"
        if truncated:
            env.reset()
    return False, f"no termination in {steps} random-policy steps (seed 0)"


def _dm_control_profile(env_id: str, probe_steps: int) -> EnvProfile:
    import numpy as np
    from dm_control import suite

    rest = env_id[len(DM_CONTROL_PREFIX) :]
    if "-" not in rest:
        raise ConfigError(f"env={env_id}: expected dm_control/<domain>-<task>, e.g. env=dm_control/cheetah-run.")
    domain, task = rest.split("-", 1)
    env = suite.load(domain, task, task_kwargs={"random": 0})
    obs_dim = sum(_flat_size(s.shape) for s in env.observation_spec().values())
    spec = env.action_spec()
    rng = np.random.default_rng(0)
    env.reset()
    terminates, evidence = False, f"no termination in {probe_steps} random-policy steps (seed 0)"
    for t in range(probe_steps):
        ts = env.step(rng.uniform(spec.minimum, spec.maximum, spec.shape))
        if ts.last():
            if ts.discount == 0:  # dm_env: a termination ends with discount 0, a time limit with discount 1
                terminates, evidence = True, f"a random policy's episode terminated at probe step {t + 1} (seed 0)"
                break
            env.reset()
    env.close()
    return EnvProfile(env_id, "dm_control", DM_CONTROL_HORIZON, obs_dim, _flat_size(spec.shape), False, None,
                      terminates, evidence)  # fmt: skip


@cache
def profile_env(env_id: str, probe_steps: int = PROBE_STEPS) -> EnvProfile | None:
    """The :class:`EnvProfile` of a gymnasium or dm-control id (cached per process); ``None`` for an id neither
    knows (the library's own envs), which then keeps every declared default.

    The env is made once (gymnasium: ``gym.make``; dm-control: ``suite.load``, no torch) and stepped with a uniform
    random policy for ``probe_steps`` steps seeded 0, resetting at time limits: a termination seen there, or
    MuJoCo's ``terminate_when_unhealthy=True``, makes ``terminates`` true. A task that terminates only on rare
    states a random policy does not reach (a goal) reads as never terminating: set ``absorbing_state=true``.
    """
    if env_id.startswith(DM_CONTROL_PREFIX):
        return _dm_control_profile(env_id, probe_steps)
    return _gym_profile(env_id, probe_steps)
