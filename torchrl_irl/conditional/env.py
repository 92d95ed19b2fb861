"""A small command-conditioned navigation task: a point mass told to drive to goal A, B or C.

The conditional-imitation setting of Codevilla et al. (2018), "End-to-end Driving via Conditional Imitation
Learning", arXiv:1710.02410, in miniature: the observation alone does not say where to go, the command does.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Sequence

import torch
from tensordict import TensorDict, TensorDictBase
from tensordict.nn import TensorDictModule
from torch import nn
from torchrl.data import Bounded, Categorical, Composite, Unbounded
from torchrl.envs import EnvBase, TransformedEnv

from torchrl_irl.envs import ObsNormStats

logger = logging.getLogger(__name__)

__all__ = [
    "COMMAND_KEY",
    "COMMAND_NAMES",
    "GOALS",
    "POINT_MASS_ENV_ID",
    "PointMassNavEnv",
    "ScriptedNavExpert",
    "make_scripted_expert",
    "point_mass_env",
]

POINT_MASS_ENV_ID = "PointMassNav-v0"
COMMAND_KEY = "command"
COMMAND_NAMES: tuple[str, ...] = ("A", "B", "C")
# Goals on an arc in front of the start box: left, straight, right (the CARLA commands, as places).
GOALS: tuple[tuple[float, float], ...] = ((-1.5, 1.5), (0.0, 2.0), (1.5, 1.5))


class PointMassNavEnv(EnvBase):
    r"""2-D point mass that must reach the goal named by its command (a TorchRL env, natively batched).

    Why 12 parameters: a network's options are its constructor's keyword arguments, as TorchRL's modules take theirs.

    State ``(p, v) ∈ R² × R²``; action ``a ∈ [−1, 1]²`` (a force). With ``dt = 0.1``::

        v' = v + dt · (max_accel · a − damping · v)
        p' = p + dt · v' + noise_std · √dt · ε,   ε ~ N(0, I)

    An episode starts at ``p ~ U[start_low, start_high]``, ``v = 0``, with a command ``c ∈ {0, 1, 2}`` (goal A,
    B or C, :data:`GOALS`) drawn uniformly unless ``command`` fixes it. It *terminates* when
    ``‖p' − g_c‖ < goal_radius`` (reward 1, the only reward: the return is the success indicator) and is
    *truncated* after ``horizon`` steps. Passing a wrong goal does nothing.

    Keys: ``observation`` (float32 ``[*, 4]``: position and velocity, no goal), ``command`` (int64 ``[*]``,
    constant within an episode; in the observation tensordict, not in ``observation``), ``action``,
    ``("next", "reward")``, ``done`` / ``terminated`` / ``truncated`` (``[*, 1]``).

    Args:
        batch_size: ``()`` for one env, ``(B,)`` for B envs stepped as one (finished envs are reset
            individually by TorchRL's auto-reset).

    Keyword Args:
        command: ``None`` (uniform per episode), an int, or an int64 tensor of shape ``batch_size`` (one
            fixed command per env).
        horizon: time limit in steps. Default 50.
        goal_radius: success radius. Default 0.2.
        noise_std: position noise per √s. Default 0.05.
        max_accel, damping, dt: dynamics (above).
        start_low, start_high: the start box. Default ``(−1, −1)`` to ``(1, 0)``.
        goals: the goal positions (one per command). Default :data:`GOALS`.
        seed: seeds the env's own generator (starts, commands, noise).

    Examples:
        >>> from torchrl.envs.utils import check_env_specs
        >>> env = PointMassNavEnv(batch_size=(4,), seed=0)
        >>> check_env_specs(env)
        >>> td = env.rollout(60, make_scripted_expert(), break_when_any_done=False)
        >>> bool(td["next", "terminated"].any(1).all())  # the scripted expert reaches every commanded goal
        True
    """

    def __init__(
        self,
        batch_size: Sequence[int] = (),
        *,
        command: int | torch.Tensor | None = None,
        horizon: int = 50,
        goal_radius: float = 0.2,
        noise_std: float = 0.05,
        max_accel: float = 4.0,
        damping: float = 1.0,
        dt: float = 0.1,
        start_low: Sequence[float] = (-1.0, -1.0),
        start_high: Sequence[float] = (1.0, 0.0),
        goals: Sequence[Sequence[float]] = GOALS,
        seed: int | None = None,
    ) -> None:
        batch_size = torch.Size(batch_size)
        if len(batch_size) > 1:
            raise ValueError(f"batch_size: expected () or (B,), got {tuple(batch_size)}.")
        if horizon < 1:
            raise ValueError(f"horizon: expected >= 1 steps, got {horizon}.")
        if goal_radius <= 0 or noise_std < 0 or dt <= 0:
            raise ValueError(
                f"goal_radius > 0, noise_std >= 0 and dt > 0 expected, got {goal_radius}, {noise_std}, {dt}."
            )
        super().__init__(device="cpu", batch_size=batch_size)
        self.goals = torch.as_tensor(goals, dtype=torch.float32)
        if self.goals.ndim != 2 or self.goals.shape[-1] != 2:
            raise ValueError(f"goals: expected [num_commands, 2] positions, got shape {tuple(self.goals.shape)}.")
        self.num_commands = int(self.goals.shape[0])
        self.horizon = int(horizon)
        self.goal_radius = float(goal_radius)
        self.noise_std = float(noise_std)
        self.max_accel = float(max_accel)
        self.damping = float(damping)
        self.dt = float(dt)
        self.start_low = torch.as_tensor(start_low, dtype=torch.float32)
        self.start_high = torch.as_tensor(start_high, dtype=torch.float32)
        self.command = command
        self._rng = torch.Generator()
        self._rng.manual_seed(0 if seed is None else int(seed))
        shape = batch_size
        self._pos = torch.zeros(*shape, 2)
        self._vel = torch.zeros(*shape, 2)
        self._cmd = torch.zeros(shape, dtype=torch.int64)
        self._t = torch.zeros(shape, dtype=torch.int64)
        self.observation_spec = Composite(
            observation=Unbounded(shape=(*shape, 4), dtype=torch.float32),
            command=Categorical(self.num_commands, shape=shape, dtype=torch.int64),
            shape=shape,
        )
        self.action_spec = Bounded(low=-1.0, high=1.0, shape=(*shape, 2), dtype=torch.float32)
        self.reward_spec = Unbounded(shape=(*shape, 1), dtype=torch.float32)
        self.full_done_spec = Composite(
            done=Categorical(2, shape=(*shape, 1), dtype=torch.bool),
            terminated=Categorical(2, shape=(*shape, 1), dtype=torch.bool),
            truncated=Categorical(2, shape=(*shape, 1), dtype=torch.bool),
            shape=shape,
        )

    # ------------------------------------------------------------------ commands
    @property
    def command(self) -> int | torch.Tensor | None:
        return self._fixed_command

    @command.setter
    def command(self, value: int | torch.Tensor | None) -> None:
        if value is not None:
            t = torch.as_tensor(value)
            if t.dtype.is_floating_point or t.dtype == torch.bool:
                raise TypeError(f"command: expected an int or int64 tensor, got dtype {t.dtype}.")
            if t.numel() and (int(t.min()) < 0 or int(t.max()) >= self.num_commands):
                raise ValueError(
                    f"command: expected values in [0, {self.num_commands}) (goals {COMMAND_NAMES[: self.num_commands]}), "
                    f"got {t.tolist()}."
                )
            if t.ndim and t.shape != self.batch_size:
                raise ValueError(
                    f"command: expected an int or a tensor of shape {tuple(self.batch_size)} (one per env), got shape "
                    f"{tuple(t.shape)}."
                )
            value = t.to(torch.int64).expand(self.batch_size).clone()
        self._fixed_command = value

    # ------------------------------------------------------------------ TorchRL API
    def _observation(self) -> dict[str, torch.Tensor]:
        return {"observation": torch.cat([self._pos, self._vel], -1).clone(), COMMAND_KEY: self._cmd.clone()}

    def _reset(self, tensordict: TensorDictBase | None = None, **kwargs) -> TensorDictBase:
        shape = self.batch_size
        mask = None if tensordict is None else tensordict.get("_reset", None)
        mask = torch.ones(shape, dtype=torch.bool) if mask is None else mask.reshape(shape).to(torch.bool)
        u = torch.rand(*shape, 2, generator=self._rng)
        start = self.start_low + u * (self.start_high - self.start_low)
        if self._fixed_command is None:
            cmd = torch.randint(0, self.num_commands, shape, generator=self._rng)
        else:
            cmd = self._fixed_command
        m2 = mask.unsqueeze(-1)
        self._pos = torch.where(m2, start, self._pos)
        self._vel = torch.where(m2, torch.zeros_like(self._vel), self._vel)
        self._cmd = torch.where(mask, cmd, self._cmd)
        self._t = torch.where(mask, torch.zeros_like(self._t), self._t)
        false = torch.zeros(*shape, 1, dtype=torch.bool)
        return TensorDict(
            {**self._observation(), "done": false, "terminated": false.clone(), "truncated": false.clone()},
            batch_size=shape,
        )

    def _step(self, tensordict: TensorDictBase) -> TensorDictBase:
        action = tensordict.get("action").to(torch.float32).clamp(-1.0, 1.0)
        self._vel = self._vel + self.dt * (self.max_accel * action - self.damping * self._vel)
        noise = torch.randn(*self.batch_size, 2, generator=self._rng) * (self.noise_std * math.sqrt(self.dt))
        self._pos = self._pos + self.dt * self._vel + noise
        self._t = self._t + 1
        goal = self.goals[self._cmd]
        terminated = (torch.linalg.vector_norm(self._pos - goal, dim=-1) < self.goal_radius).unsqueeze(-1)
        truncated = (self._t >= self.horizon).unsqueeze(-1) & ~terminated
        return TensorDict(
            {
                **self._observation(),
                "reward": terminated.to(torch.float32),
                "done": terminated | truncated,
                "terminated": terminated,
                "truncated": truncated,
            },
            batch_size=self.batch_size,
        )

    def _set_seed(self, seed: int | None) -> None:
        self._rng.manual_seed(0 if seed is None else int(seed))


class ScriptedNavExpert(nn.Module):
    """The scripted expert: a saturated PD controller toward the commanded goal, ``a = clip(kp·e − kd·v)``.

    ``e = g_c − p``. With the default dynamics (``max_accel=4``, ``damping=1``), ``kp=1, kd=0.75`` is critically
    damped: ``s² + (4 kd + 1) s + 4 kp = (s + 2)²``.
    """

    def __init__(self, goals: Sequence[Sequence[float]] = GOALS, *, kp: float = 1.0, kd: float = 0.75) -> None:
        super().__init__()
        self.register_buffer("goals", torch.as_tensor(goals, dtype=torch.float32))
        self.kp = float(kp)
        self.kd = float(kd)

    def forward(self, observation: torch.Tensor, command: torch.Tensor) -> torch.Tensor:
        command = command.reshape(observation.shape[:-1]).long()
        pos, vel = observation[..., :2], observation[..., 2:4]
        return (self.kp * (self.goals[command] - pos) - self.kd * vel).clamp(-1.0, 1.0)


def make_scripted_expert(
    goals: Sequence[Sequence[float]] = GOALS, *, kp: float = 1.0, kd: float = 0.75
) -> TensorDictModule:
    """The scripted expert as a TorchRL policy (reads ``observation`` and ``command``, writes ``action``)."""
    return TensorDictModule(
        ScriptedNavExpert(goals, kp=kp, kd=kd), in_keys=["observation", COMMAND_KEY], out_keys=["action"]
    )


def point_mass_env(num_envs: int = 1, *, seed: int | None = None, obs_norm: ObsNormStats | None = None) -> EnvBase:
    """``PointMassNavEnv`` (batched ``[num_envs]`` when ``num_envs > 1``), seeded, with ``observation_norm`` written
    by ``obs_norm``'s frozen statistics when given; module-level, so a worker process can build it
    (``functools.partial(point_mass_env, 4, obs_norm=stats)``)."""
    env = PointMassNavEnv((num_envs,) if num_envs > 1 else (), seed=seed)
    return TransformedEnv(env, obs_norm.transform()) if obs_norm is not None else env
