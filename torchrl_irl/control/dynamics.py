"""Dynamics behind one interface for LQR/iLQR: a torch model (autograd), MuJoCo (finite differences), or
time-varying linear-Gaussian dynamics fitted from rollouts.

Every source maps a batch of states ``x (B, n)`` and controls ``u (B, m)`` at time ``t`` to the next state and
linearises along a whole trajectory at once: ``linearize(X, U)`` with ``X (B, T, n)``, ``U (B, T, m)`` returns
``F_x (B, T, n, n)`` and ``F_u (B, T, n, m)``.
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from collections.abc import Callable

import gymnasium as gym
import mujoco
import numpy as np
import torch

__all__ = [
    "Dynamics",
    "LinearGaussianDynamics",
    "MujocoDynamics",
    "PendulumDynamics",
    "SampledDynamics",
    "TorchDynamics",
]


class Dynamics(ABC):
    """``x_{t+1} = f_t(x_t, u_t)`` for a batch of states; subclasses set ``state_dim`` and ``action_dim``."""

    state_dim: int
    action_dim: int

    @abstractmethod
    def step(self, x: torch.Tensor, u: torch.Tensor, t: int) -> torch.Tensor:
        """Next states ``(B, n)`` from states ``(B, n)`` and controls ``(B, m)`` at time ``t``."""

    @abstractmethod
    def linearize(self, X: torch.Tensor, U: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """Jacobians ``(F_x, F_u)`` of ``f_t`` at ``(X[:, t], U[:, t])`` for every ``t``."""

    def rollout(self, x0: torch.Tensor, U: torch.Tensor) -> torch.Tensor:
        """States ``(B, T + 1, n)`` of the open-loop controls ``U (B, T, m)`` from ``x0 (B, n)``."""
        X = [x0]
        for t in range(U.shape[1]):
            X.append(self.step(X[-1], U[:, t], t))
        return torch.stack(X, 1)


class TorchDynamics(Dynamics):
    """A differentiable torch model ``fn(x, u) -> x'``, linearised by autograd (``torch.func.jacrev`` + ``vmap``).

    Args:
        fn: the model; elementwise over leading dimensions (one state per row), made of vmappable torch ops.
        state_dim, action_dim: ``n`` and ``m``.
    """

    def __init__(self, fn: Callable[[torch.Tensor, torch.Tensor], torch.Tensor], state_dim: int, action_dim: int):
        self.fn = fn
        self.state_dim, self.action_dim = state_dim, action_dim

    def step(self, x: torch.Tensor, u: torch.Tensor, t: int) -> torch.Tensor:
        return self.fn(x, u)

    def linearize(self, X: torch.Tensor, U: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        lead = X.shape[:-1]
        x, u = X.reshape(-1, self.state_dim).detach(), U.reshape(-1, self.action_dim).detach()
        F_x, F_u = torch.func.vmap(torch.func.jacrev(self.fn, argnums=(0, 1)))(x, u)
        return F_x.reshape(*lead, self.state_dim, self.state_dim), F_u.reshape(*lead, self.state_dim, self.action_dim)


class PendulumDynamics(TorchDynamics):
    """gymnasium ``Pendulum-v1``'s equations of motion on the state ``x = (θ, θ̇)``, exactly as the env steps.

    ``u`` is clipped to ``±max_torque``, then ``θ̇' = clip(θ̇ + (3g/(2l) sin θ + 3/(m l²) u) dt, ±max_speed)`` and
    ``θ' = θ + θ̇' dt`` (semi-implicit Euler, ``dt = 0.05``). The observation is ``(cos θ, sin θ, θ̇)``
    (:meth:`observation`) and the env's cost ``angle_normalize(θ)² + 0.1 θ̇² + 0.001 u²`` is
    :func:`torchrl_irl.control.tasks.pendulum_cost`.
    """

    def __init__(
        self,
        *,
        g: float = 10.0,
        m: float = 1.0,
        l: float = 1.0,  # noqa: E741 - the env names it l
        dt: float = 0.05,
        max_torque: float = 2.0,
        max_speed: float = 8.0,
    ) -> None:
        self.g, self.m, self.l, self.dt, self.max_torque, self.max_speed = g, m, l, dt, max_torque, max_speed
        super().__init__(self._f, state_dim=2, action_dim=1)

    def _f(self, x: torch.Tensor, u: torch.Tensor) -> torch.Tensor:
        th, thdot = x[..., 0], x[..., 1]
        u = u[..., 0].clamp(-self.max_torque, self.max_torque)
        acc = 3 * self.g / (2 * self.l) * torch.sin(th) + 3.0 / (self.m * self.l**2) * u
        newthdot = (thdot + acc * self.dt).clamp(-self.max_speed, self.max_speed)
        return torch.stack([th + newthdot * self.dt, newthdot], -1)

    @staticmethod
    def observation(x: torch.Tensor) -> torch.Tensor:
        return torch.stack([torch.cos(x[..., 0]), torch.sin(x[..., 0]), x[..., 1]], -1)


class MujocoDynamics(Dynamics):
    """One env step of a MuJoCo model (``frame_skip`` physics steps), linearised by ``mujoco.mjd_transitionFD``.

    The state is ``x = (qpos, qvel)``; models with quaternion joints (``nq != nv``) or actuator activations
    (``na > 0``) are refused, since their tangent space differs from ``x``. Everything runs on a private
    ``MjData``, never on the env the user holds. The env step is ``frame_skip`` physics steps with the control
    held, so the step Jacobians chain the per-substep ones::

        F_x = A_k ⋯ A_1,     F_u = Σ_j A_k ⋯ A_{j+1} B_j

    Args:
        model: an ``mujoco.MjModel``.
        frame_skip: physics steps per env step.

    Keyword Args:
        eps: finite-difference step. ``centered``: centred differences (default true).
        method: ``"transition_fd"`` (MuJoCo's ``mjd_transitionFD`` per physics step, chained), ``"step_fd"``
            (central differences of the whole env step, ``2 (n + m)`` steps per point: the one choice for the
            RK4 integrator, which ``mjd_transitionFD`` refuses — ``InvertedPendulum-v5`` uses it) or ``"auto"``
            (``step_fd`` for RK4, else ``transition_fd``).
    """

    def __init__(
        self, model, frame_skip: int, *, eps: float = 1e-6, centered: bool = True, method: str = "auto"
    ) -> None:
        if model.nq != model.nv or model.na != 0:
            raise ValueError(
                f"MujocoDynamics: the state (qpos, qvel) must be the tangent space; got nq={model.nq}, nv={model.nv}, "
                f"na={model.na}. Models with free/ball joints or stateful actuators are not supported."
            )
        if frame_skip < 1:
            raise ValueError(f"frame_skip: expected >= 1, got {frame_skip}.")
        if method not in ("auto", "transition_fd", "step_fd"):
            raise ValueError(f"method: expected 'auto', 'transition_fd' or 'step_fd', got {method!r}.")
        rk4 = model.opt.integrator == mujoco.mjtIntegrator.mjINT_RK4
        if method == "transition_fd" and rk4:
            raise ValueError(
                "method='transition_fd': mjd_transitionFD does not support the RK4 integrator; use 'step_fd'."
            )
        self.method = ("step_fd" if rk4 else "transition_fd") if method == "auto" else method
        self._mj = mujoco  # one handle on the bindings for the hot loops
        self.model, self.frame_skip, self.eps, self.centered = model, frame_skip, eps, centered
        self.data = mujoco.MjData(model)
        self.nq, self.nu = model.nq, model.nu
        self.state_dim, self.action_dim = 2 * model.nv, model.nu

    @classmethod
    def from_env(cls, env_id: str, **kwargs) -> MujocoDynamics:
        """The model and ``frame_skip`` of a gymnasium MuJoCo env (e.g. ``InvertedPendulum-v5``)."""
        env = gym.make(env_id)
        base = env.unwrapped
        if not hasattr(base, "model") or not hasattr(base, "frame_skip"):
            raise ValueError(f"{env_id}: not a gymnasium MuJoCo env (no model/frame_skip).")
        dyn = cls(base.model, base.frame_skip, **kwargs)
        env.close()
        return dyn

    def _set(self, x: np.ndarray, u: np.ndarray) -> None:
        mj, d = self._mj, self.data
        mj.mj_resetData(self.model, d)
        d.qpos[:] = x[: self.nq]
        d.qvel[:] = x[self.nq :]
        d.ctrl[:] = u
        mj.mj_forward(self.model, d)

    def _check(self, x: torch.Tensor, u: torch.Tensor) -> None:
        if x.shape[-1] != self.state_dim or u.shape[-1] != self.action_dim:
            raise ValueError(
                f"MujocoDynamics: expected states (..., {self.state_dim}) and controls (..., {self.action_dim}), "
                f"got {tuple(x.shape)} and {tuple(u.shape)}."
            )

    def step(self, x: torch.Tensor, u: torch.Tensor, t: int) -> torch.Tensor:
        self._check(x, u)
        xs, us = x.detach().cpu().double().numpy(), u.detach().cpu().double().numpy()
        out = np.empty_like(xs)
        for b in range(xs.shape[0]):
            self._set(xs[b], us[b])
            self._mj.mj_step(self.model, self.data, nstep=self.frame_skip)
            out[b, : self.nq], out[b, self.nq :] = self.data.qpos, self.data.qvel
        return torch.as_tensor(out, dtype=x.dtype, device=x.device)

    def linearize(self, X: torch.Tensor, U: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        self._check(X, U)
        lead = X.shape[:-1]
        n, m = self.state_dim, self.action_dim
        x = X.detach().reshape(-1, n).double()
        u = U.detach().reshape(-1, m).double()
        if self.method == "step_fd":
            F_x, F_u = self._step_fd(x, u)
        else:
            F_x, F_u = self._transition_fd(x.cpu().numpy(), u.cpu().numpy())
        to = dict(dtype=X.dtype, device=X.device)
        return F_x.to(**to).reshape(*lead, n, n), F_u.to(**to).reshape(*lead, n, m)

    def _transition_fd(self, xs: np.ndarray, us: np.ndarray) -> tuple[torch.Tensor, torch.Tensor]:
        n, m = self.state_dim, self.action_dim
        F_x, F_u = np.empty((xs.shape[0], n, n)), np.empty((xs.shape[0], n, m))
        A_j, B_j = np.empty((n, n)), np.empty((n, m))
        for i in range(xs.shape[0]):
            self._set(xs[i], us[i])
            A, Bm = np.eye(n), np.zeros((n, m))
            for _ in range(self.frame_skip):
                self._mj.mjd_transitionFD(self.model, self.data, self.eps, self.centered, A_j, B_j, None, None)
                A, Bm = A_j @ A, A_j @ Bm + B_j
                self._mj.mj_step(self.model, self.data)
            F_x[i], F_u[i] = A, Bm
        return torch.as_tensor(F_x), torch.as_tensor(F_u)

    def _step_fd(self, x: torch.Tensor, u: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """Central differences of the whole env step, all points and directions in one batch."""
        N, n, m = x.shape[0], self.state_dim, self.action_dim
        d = n + m
        eye = self.eps * torch.eye(d, dtype=x.dtype)
        z = torch.cat([x, u], -1)
        plus = (z[:, None] + eye).reshape(-1, d)
        minus = (z[:, None] - eye).reshape(-1, d)
        both = torch.cat([plus, minus])
        nxt = self.step(both[:, :n], both[:, n:], 0)
        diff = (nxt[: N * d] - nxt[N * d :]).reshape(N, d, n) / (2 * self.eps)
        J = diff.transpose(-1, -2)  # (N, n, d)
        return J[..., :n], J[..., n:]


class LinearGaussianDynamics(Dynamics):
    """Time-varying linear-Gaussian dynamics ``x_{t+1} ~ N(A_t x_t + B_t u_t + c_t, Σ_t)``, one per condition.

    Fitted by ridge regression of ``x_{t+1}`` on ``(x_t, u_t, 1)`` from sampled rollouts, separately for each
    initial condition and time step (Levine & Abbeel 2014, arXiv:1501.05611, without the GMM prior: a ridge
    penalty ``regularization · ‖[A B]‖²`` plays its part when samples are few). For a simulator that is a black box.

    Args:
        A, B, c, cov: ``(C, T, n, n)``, ``(C, T, n, m)``, ``(C, T, n)``, ``(C, T, n, n)`` for ``C`` conditions.
    """

    def __init__(self, A: torch.Tensor, B: torch.Tensor, c: torch.Tensor, cov: torch.Tensor) -> None:
        self.A, self.B, self.c, self.cov = A, B, c, cov
        self.state_dim, self.action_dim = A.shape[-1], B.shape[-1]

    @classmethod
    def fit(cls, X: torch.Tensor, U: torch.Tensor, *, regularization: float = 1e-6) -> LinearGaussianDynamics:
        """Fit from ``X (C, N, T + 1, n)`` and ``U (C, N, T, m)``: ``N`` rollouts for each of ``C`` conditions.

        Raises:
            ValueError: on mismatched shapes, non-finite samples, or fewer than 2 rollouts per condition.
        """
        if X.dim() != 4 or U.dim() != 4 or X.shape[:2] != U.shape[:2] or X.shape[2] != U.shape[2] + 1:
            raise ValueError(
                f"LinearGaussianDynamics.fit: expected X (C, N, T+1, n) and U (C, N, T, m), got {tuple(X.shape)} "
                f"and {tuple(U.shape)}."
            )
        C, N, T1, n = X.shape
        m = U.shape[-1]
        if N < 2:
            raise ValueError(f"LinearGaussianDynamics.fit: need at least 2 rollouts per condition, got N={N}.")
        for name, v in (("X", X), ("U", U)):
            if not torch.isfinite(v).all():
                idx = torch.nonzero(~torch.isfinite(v))[0].tolist()
                raise ValueError(f"LinearGaussianDynamics.fit: {name} has a non-finite entry at {idx}.")
        # centre the regressors so that the ridge penalty shrinks A, B but never the offset
        Z = torch.cat([X[:, :, :-1], U], -1).transpose(1, 2)  # (C, T, N, n + m)
        Y = X[:, :, 1:].transpose(1, 2)  # (C, T, N, n)
        z_mean, y_mean = Z.mean(2, keepdim=True), Y.mean(2, keepdim=True)
        Zc, Yc = Z - z_mean, Y - y_mean
        gram = Zc.transpose(-1, -2) @ Zc + regularization * N * torch.eye(n + m, dtype=X.dtype)
        W = torch.linalg.solve(gram, Zc.transpose(-1, -2) @ Yc).transpose(-1, -2)  # (C, T, n, n + m)
        c = (y_mean - z_mean @ W.transpose(-1, -2)).squeeze(2)
        resid = Yc - Zc @ W.transpose(-1, -2)
        cov = resid.transpose(-1, -2) @ resid / max(N - 1, 1)
        return cls(W[..., :n], W[..., n:], c, cov)

    def step(self, x: torch.Tensor, u: torch.Tensor, t: int) -> torch.Tensor:
        if x.shape[0] != self.A.shape[0]:
            # a batch of several candidates per condition (iLQR's line search) repeats the conditions
            reps = x.shape[0] // self.A.shape[0]
            A, B, c = (v[:, t].repeat(reps, *([1] * (v.dim() - 2))) for v in (self.A, self.B, self.c))
        else:
            A, B, c = self.A[:, t], self.B[:, t], self.c[:, t]
        return (A @ x.unsqueeze(-1)).squeeze(-1) + (B @ u.unsqueeze(-1)).squeeze(-1) + c

    def linearize(self, X: torch.Tensor, U: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        T = U.shape[1]
        if X.shape[0] != self.A.shape[0] or T > self.A.shape[1]:
            raise ValueError(
                f"LinearGaussianDynamics: fitted for {self.A.shape[0]} conditions and {self.A.shape[1]} steps, "
                f"asked to linearise a batch of {X.shape[0]} over {T} steps."
            )
        return self.A[:, :T], self.B[:, :T]


class SampledDynamics(Dynamics):
    """A black-box simulator stepped for the forward pass, with derivatives from fitted linear-Gaussian dynamics.

    iLQR's line search then measures the true cost of every candidate (so the cost stays monotone on the real
    system, and a fit the optimiser could exploit never decides a step), while the backward pass uses only the
    regression. ``samples`` counts the simulator steps taken (env samples).

    Args:
        simulator: anything with ``step(x, u, t)`` (a :class:`Dynamics` used as a black box).
        fitted: the :class:`LinearGaussianDynamics` fitted around the current trajectories.
    """

    def __init__(self, simulator: Dynamics, fitted: LinearGaussianDynamics) -> None:
        self.simulator, self.fitted = simulator, fitted
        self.state_dim, self.action_dim = simulator.state_dim, simulator.action_dim
        self.samples = 0

    def step(self, x: torch.Tensor, u: torch.Tensor, t: int) -> torch.Tensor:
        self.samples += x.shape[0]
        return self.simulator.step(x, u, t)

    def linearize(self, X: torch.Tensor, U: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        return self.fitted.linearize(X, U)


def angle_normalize(x: torch.Tensor) -> torch.Tensor:
    """``((x + π) mod 2π) − π``, as gymnasium's Pendulum (gradient 1 almost everywhere)."""
    return torch.remainder(x + math.pi, 2 * math.pi) - math.pi
