"""Control tasks for iLQR/GPS on gymnasium envs: dynamics, cost, observation map, state access, initial guess.

A :class:`ControlTask` is the one checked adapter between a gymnasium env and the controllers: it reads the
simulator state of a reset env (``Pendulum-v1``'s ``state``, a MuJoCo env's ``qpos``/``qvel``), maps states to
the env's observations in torch (so that a policy of observations is differentiable in the state), and knows
the task's cost and a sensible initial control guess.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import gymnasium as gym
import numpy as np
import torch

from torchrl_irl.control.costs import InvertedPendulumCost, PendulumCost, ReacherCost
from torchrl_irl.control.dynamics import Dynamics, MujocoDynamics, PendulumDynamics
from torchrl_irl.control.ilqr import TrajectoryCost, quadratize
from torchrl_irl.control.lqr import lqr_backward

__all__ = ["ControlTask", "make_task", "TASKS"]

TASKS = ("Pendulum-v1", "InvertedPendulum-v5", "Reacher-v5")


@dataclass
class ControlTask:
    """Everything iLQR and GPS need about one env.

    Attributes:
        env_id: the gymnasium id. ``horizon``: the episode length optimised and evaluated.
        dynamics: the model iLQR optimises through. ``cost``: the task cost (minus the env reward where that is
            smooth; a stated surrogate otherwise).
        observation: ``x (..., n) -> obs (..., d)``, the env's observation of a state, in torch.
        get_state: reads the state ``(n,)`` of a (reset) gymnasium env.
        initial_guess: ``(x0 (B, n), T) -> U (B, T, m)``, iLQR's starting controls.
        control_low, control_high: the action bounds.
        ilqr_options: keyword arguments for :class:`~torchrl_irl.control.ilqr.ILQR`. Every task of
            :func:`make_task` leaves them empty: all, the MuJoCo ones included, run ILQR's default line search (11
            step sizes, 1 to 2^-10, tried in one batch).
    """

    env_id: str
    horizon: int
    dynamics: Dynamics
    cost: TrajectoryCost
    observation: Callable[[torch.Tensor], torch.Tensor]
    get_state: Callable[[gym.Env], np.ndarray]
    initial_guess: Callable[[torch.Tensor, int], torch.Tensor]
    control_low: torch.Tensor
    control_high: torch.Tensor
    ilqr_options: dict = field(default_factory=dict)

    @property
    def state_dim(self) -> int:
        return self.dynamics.state_dim

    @property
    def action_dim(self) -> int:
        return self.dynamics.action_dim

    def make_env(self) -> gym.Env:
        return gym.make(self.env_id, max_episode_steps=self.horizon)

    def initial_states(self, seeds: list[int]) -> torch.Tensor:
        """States ``(len(seeds), n)`` of the env reset with each seed (the env's own initial distribution)."""
        env = self.make_env()
        states = []
        for s in seeds:
            env.reset(seed=int(s))
            states.append(self.get_state(env))
        env.close()
        return torch.as_tensor(np.stack(states), dtype=torch.float64)

    def run_episode(self, env: gym.Env, seed: int, act: Callable[[np.ndarray, np.ndarray, int], np.ndarray]) -> float:
        """One episode of ``env`` reset with ``seed``, acting ``act(obs, state, t)``; the sum of the env's own
        (true) reward until it terminates or is truncated."""
        obs, _ = env.reset(seed=int(seed))
        total, t = 0.0, 0
        while True:
            obs, reward, terminated, truncated, _ = env.step(act(obs, self.get_state(env), t))
            total += float(reward)
            t += 1
            if terminated or truncated:
                return total


def _zeros_guess(m: int) -> Callable[[torch.Tensor, int], torch.Tensor]:
    return lambda x0, T: x0.new_zeros(x0.shape[0], T, m)


def pendulum_energy_guess(
    dynamics: PendulumDynamics, *, gain: float = 1.0
) -> Callable[[torch.Tensor, int], torch.Tensor]:
    """An energy-pumping rollout as iLQR's initial guess for the swing-up.

    From a zero guess iLQR stalls in a local minimum that never swings up (cost ≈ 1100 per episode, about a
    random policy's; ``benchmarks/gps.py`` reports it). This guess pumps energy ``E = θ̇²/6 + 5 (cos θ − 1)``
    (zero upright at rest) with ``u = −gain · E · θ̇`` and switches to a PD law near the top; iLQR then optimises
    from its controls.
    """

    def guess(x0: torch.Tensor, T: int) -> torch.Tensor:
        x, us = x0, []
        for t in range(T):
            th, w = x[:, 0], x[:, 1]
            energy = w**2 / 6 + 5 * (torch.cos(th) - 1)
            u = torch.where(torch.cos(th) > 0.85, -10 * torch.sin(th) - 2 * w, -gain * energy * w)
            u = u.clamp(-dynamics.max_torque, dynamics.max_torque)[:, None]
            us.append(u)
            x = dynamics.step(x, u, t)
        return torch.stack(us, 1)

    return guess


def lqr_feedback_guess(
    dynamics: Dynamics, cost: TrajectoryCost, low: torch.Tensor, high: torch.Tensor, *, horizon: int = 400
) -> Callable[[torch.Tensor, int], torch.Tensor]:
    """iLQR's initial guess for a task balanced at ``x = 0, u = 0``: the rollout of the (near) infinite-horizon
    LQR feedback ``u = K₀ x`` of the linearisation there (dynamics by the task's own derivatives, the cost's
    quadratic expansion by autograd). From a zero guess the unstable pole falls over the long horizon and iLQR
    needs many more iterations to catch it."""
    n, m = dynamics.state_dim, dynamics.action_dim
    x, u = torch.zeros(1, 1, n, dtype=torch.float64), torch.zeros(1, 1, m, dtype=torch.float64)
    F_x, F_u = dynamics.linearize(x, u)
    g, H = quadratize(cost.running, x, u)
    T = horizon
    rep = lambda v: v.expand(1, T, *v.shape[2:])  # noqa: E731
    gains = lqr_backward(
        rep(F_x),
        rep(F_u),
        torch.zeros(1, T, n, dtype=torch.float64),
        torch.zeros(1, T, m, dtype=torch.float64),
        rep(H[..., :n, :n]),
        rep(H[..., n:, n:]),
        rep(H[..., n:, :n]),
        torch.zeros(1, n, dtype=torch.float64),
        H[0, :, :n, :n],
    )
    K0 = gains.K[0, 0]

    def guess(x0: torch.Tensor, T: int) -> torch.Tensor:
        x, us = x0, []
        for t in range(T):
            u = torch.maximum(torch.minimum(x @ K0.T, high), low)
            us.append(u)
            x = dynamics.step(x, u, t)
        return torch.stack(us, 1)

    return guess


def _reacher_observation(x: torch.Tensor) -> torch.Tensor:
    q, v = x[..., :4], x[..., 4:]
    tip = ReacherCost.fingertip(x) - ReacherCost.target(x)
    return torch.cat([torch.cos(q[..., :2]), torch.sin(q[..., :2]), q[..., 2:], v[..., :2], tip], -1)


def _mujoco_state(env: gym.Env) -> np.ndarray:
    data = env.unwrapped.data
    return np.concatenate([data.qpos, data.qvel]).copy()


def make_task(env_id: str, *, horizon: int | None = None, initial_guess: str = "auto") -> ControlTask:
    """The control task for ``env_id`` (one of :data:`TASKS`).

    Args:
        env_id: ``Pendulum-v1`` (analytic torch model), ``InvertedPendulum-v5`` or ``Reacher-v5`` (MuJoCo FD).

    Keyword Args:
        horizon: episode length (default: the env's own, 250 for InvertedPendulum — see the README).
        initial_guess: ``"auto"`` (Pendulum: energy pumping; InvertedPendulum: the LQR feedback of the upright
            linearisation, :func:`lqr_feedback_guess`; Reacher: zeros) or ``"zeros"``.
    """
    if initial_guess not in ("auto", "zeros"):
        raise ValueError(f"initial_guess: expected 'auto' or 'zeros', got {initial_guess!r}.")
    one = torch.ones(1, dtype=torch.float64)
    if env_id == "Pendulum-v1":
        dyn = PendulumDynamics()
        guess = pendulum_energy_guess(dyn) if initial_guess == "auto" else _zeros_guess(1)
        return ControlTask(
            env_id,
            horizon or 200,
            dyn,
            PendulumCost(),
            PendulumDynamics.observation,
            lambda env: np.asarray(env.unwrapped.state, dtype=np.float64).copy(),
            guess,
            -2.0 * one,
            2.0 * one,
        )
    if env_id == "InvertedPendulum-v5":
        dyn, cost = MujocoDynamics.from_env(env_id), InvertedPendulumCost()
        guess = lqr_feedback_guess(dyn, cost, -3.0 * one, 3.0 * one) if initial_guess == "auto" else _zeros_guess(1)
        return ControlTask(
            env_id,
            horizon or 250,
            dyn,
            cost,
            lambda x: x,
            _mujoco_state,
            guess,
            -3.0 * one,
            3.0 * one,
        )
    if env_id == "Reacher-v5":
        dyn = MujocoDynamics.from_env(env_id)
        two = torch.ones(2, dtype=torch.float64)
        return ControlTask(
            env_id,
            horizon or 50,
            dyn,
            ReacherCost(),
            _reacher_observation,
            _mujoco_state,
            _zeros_guess(2),
            -two,
            two,
        )
    raise ValueError(f"env: no control task for {env_id!r}; known: {', '.join(TASKS)}.")
