"""Guided Policy Search by dual gradient descent: the iteration (:class:`GuidedPolicySearch`), the loop around it
(:class:`GPSTrainer`), its diagnostics, and evaluation on the env.

One iteration, exactly the deck's three steps (``000_…``, "How to Solve this Optimization?") on the augmented
Lagrangian ``L(τ, θ, λ) = c(τ) + Σ_t λ_tᵀ (π_θ(x_t) − u_t) + ρ/2 ‖π_θ(x_t) − u_t‖²``:

1. ``τ ← argmin_τ L``: iLQR from every initial condition, warm-started at the previous controls, on
   :class:`~torchrl_irl.control.lagrangian.AugmentedLagrangianCost` (the policy frozen);
2. ``θ ← argmin_θ L``: supervised regression on all ``(x_t, u_t)`` with
   :class:`~torchrl_irl.objectives.gps.GPSPolicyLoss` (``c(τ)`` is constant in ``θ``);
3. ``λ ← λ + α (π_θ(x_t) − u_t)``: the dual step — ``dL/dλ_t`` is the constraint residual — with
   ``α = dual_lr`` (default: ``ρ``, the method of multipliers);

then ``ρ ← min(ρ · rho_growth, rho_max)`` (the documented schedule: geometric growth from ``rho_init``, capped).

With ``dynamics="lg"`` the trajectory step first samples rollouts of the current linear-Gaussian controller
``u = ū_t + K_t (x − x̄_t) + σ ε`` in the simulator, fits time-varying linear-Gaussian dynamics per condition
(:class:`~torchrl_irl.control.dynamics.LinearGaussianDynamics`, Levine & Abbeel 2014) and runs iLQR with the
fit's derivatives and the simulator's forward passes (:class:`~torchrl_irl.control.dynamics.SampledDynamics`:
the line search accepts a step only if the *real* cost drops, in place of Levine & Abbeel's KL trust region);
all those simulator steps are the env samples GPS uses.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Callable

import numpy as np
import torch
from tensordict import TensorDict
from tensordict.nn import TensorDictModule
from torch import nn
from tqdm import tqdm

from torchrl_irl.control import (
    ILQR,
    ILQRResult,
    LinearGaussianDynamics,
    SampledDynamics,
    lqr_backward,
    quadratize,
    trajectory_cost,
)
from torchrl_irl.control.lagrangian import AugmentedLagrangianCost
from torchrl_irl.control.tasks import ControlTask
from torchrl_irl.devices import check_on_device, module_device, to_device
from torchrl_irl.envs import ObsNormStats
from torchrl_irl.objectives.gps import GPSPolicyLoss
from torchrl_irl.trainers.base import Trainer, TrainerHooks, TrainResult

logger = logging.getLogger(__name__)

__all__ = [
    "GPSTrainer",
    "ObservationStandardizer",
    "GuidedPolicySearch",
    "evaluate_ilqr",
    "evaluate_policy",
    "evaluate_random",
    "policy_function",
]


class ObservationStandardizer(nn.Module):
    """``(obs − loc) / scale`` as the policy's first layer, its statistics frozen from the first θ-step's pairs.

    The buffers travel with the policy's weights (checkpoints, the plain-tensor view iLQR differentiates).
    States near an equilibrium (``InvertedPendulum-v5`` starts within 0.01 of upright) span a tiny range; without
    this the MLP cannot express the large feedback gains of the iLQR controller in a few hundred Adam steps.
    """

    def __init__(self, dim: int, *, min_scale: float = 1e-2) -> None:
        super().__init__()
        self.min_scale = min_scale
        self.register_buffer("loc", torch.zeros(dim))
        self.register_buffer("scale", torch.ones(dim))
        self.register_buffer("fitted", torch.zeros((), dtype=torch.bool))

    def fit(self, observations: torch.Tensor) -> None:
        stats = ObsNormStats.from_observations(
            observations.reshape(-1, observations.shape[-1]), min_scale=self.min_scale
        )
        self.loc.copy_(stats.loc)
        self.scale.copy_(stats.scale)
        self.fitted.fill_(True)

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        return (obs - self.loc) / self.scale


def policy_function(actor: TensorDictModule) -> Callable[[torch.Tensor], torch.Tensor]:
    """The actor as a plain-tensor function ``obs (..., d) -> action (..., m)`` in the caller's dtype and on the
    caller's device: the network runs wherever its parameters live (the iLQR side stays on the CPU; the moves are
    differentiable, so the cost's expansion still sees the policy's Jacobian)."""
    net = actor.module

    def fn(obs: torch.Tensor) -> torch.Tensor:
        param = next(net.parameters())
        return net(obs.to(device=param.device, dtype=param.dtype)).to(device=obs.device, dtype=obs.dtype)

    return fn


class GuidedPolicySearch:
    """One GPS iteration at a time on a :class:`~torchrl_irl.control.tasks.ControlTask` (see the module docstring);
    :class:`GPSTrainer` runs the loop. The constructor takes 18 keyword settings: each is a distinct knob of one of
    the three steps or of the sampled dynamics, and grouping them would only hide which step reads which.

    Why 20 parameters: a trainer is built from its parts, each passed by keyword so the recipe shows what the loop uses.

    Args:
        task: dynamics, cost and observation map.
        loss: the policy loss (its actor is the policy being trained).
        optimizer: over ``loss.parameters()``.
        initial_states: ``(B, n)``, one optimised trajectory each.

    Keyword Args:
        rho_init, rho_growth, rho_max: the penalty schedule ``ρ_k = min(rho_init · rho_growth^k, rho_max)``.
        dual_lr: the dual step ``α`` (``None``: ``α = ρ``); ``0`` disables the dual step (penalty only).
        policy_epochs, minibatch_size: the supervised step per iteration.
        ilqr_iterations: iLQR iterations per trajectory step (the first step runs ``first_ilqr_iterations``).
        dynamics: ``"model"`` (the task's) or ``"lg"`` (fitted linear-Gaussian, see the module docstring).
        lg_samples, lg_noise: rollouts per condition and the exploration noise ``σ`` for ``"lg"``.
        augment_samples, augment_noise: extra pairs per trajectory pair for the θ-step, from the iLQR
            controller around it: ``x_t + δ`` with ``δ ~ N(0, augment_noise²)`` labelled ``u_t + K_t δ`` (GPS trains
            on samples of the trajectory distribution, not one path; Levine & Abbeel 2014). Default none.
        lg_tracking: with ``"lg"``, the feedback of the sampled rollouts. ``False`` (default): the last backward
            pass's ``K_t`` (zero, i.e. open loop, before the first fit). ``True``: a frozen-time LQR gain of the fit
            so far — after each step ``t`` the samples' ``(x_t, u_t, x_{t+1})`` give ``A_t, B_t``, whose LQR gain
            on the cost's curvature at ``x̄_{t+1}`` keeps the next step's samples near the nominal trajectory.
            Open-loop samples around an unstable trajectory (a pendulum held upright) spread over the whole state
            space within tens of steps, and a linear fit of them is not the local dynamics.
        coupling: ``False`` drops the coupling — iLQR on the task cost alone, no dual step (``λ`` stays 0) — so
            the policy step is behavioural cloning (MSE) of the same iLQR trajectories: the ablation of GPS.
        generator: for minibatch order and the ``"lg"`` exploration noise (a CPU generator on every device).

    Devices: the policy, its loss and optimiser run where ``loss``'s parameters live (the recipes' ``device=``);
    the trajectory optimiser (iLQR, LQR, the dynamics and their fits, float64) and the simulator stay on the CPU.
    The θ-step's pairs move to the device once per iteration; iLQR calls the policy through
    :func:`policy_function`, which moves its inputs there and its actions back.
    """

    def __init__(
        self,
        task: ControlTask,
        loss: GPSPolicyLoss,
        optimizer: torch.optim.Optimizer,
        initial_states: torch.Tensor,
        *,
        rho_init: float = 1.0,
        rho_growth: float = 1.5,
        rho_max: float = 100.0,
        dual_lr: float | None = None,
        policy_epochs: int = 50,
        minibatch_size: int = 256,
        ilqr_iterations: int = 10,
        first_ilqr_iterations: int = 100,
        dynamics: str = "model",
        lg_samples: int = 20,
        lg_noise: float = 0.1,
        augment_samples: int = 0,
        augment_noise: float = 0.0,
        lg_tracking: bool = False,
        coupling: bool = True,
        generator: torch.Generator | None = None,
    ) -> None:
        if dynamics not in ("model", "lg"):
            raise ValueError(f"dynamics: expected 'model' or 'lg', got {dynamics!r}.")
        if lg_tracking and dynamics != "lg":
            raise ValueError("lg_tracking=True: the tracking feedback is for the fit's rollouts; set dynamics='lg'.")
        if initial_states.dim() != 2 or initial_states.shape[-1] != task.state_dim:
            raise ValueError(
                f"initial_states: expected (B, {task.state_dim}) for {task.env_id}, got {tuple(initial_states.shape)}."
            )
        if rho_init <= 0 or rho_growth < 1 or rho_max < rho_init:
            raise ValueError(
                f"rho schedule: expected rho_init > 0, rho_growth >= 1, rho_max >= rho_init; got {rho_init}, "
                f"{rho_growth}, {rho_max}."
            )
        self.task, self.loss, self.optimizer = task, loss, optimizer
        self.x0 = initial_states.to(torch.float64)
        self.rho_init, self.rho_growth, self.rho_max, self.dual_lr = rho_init, rho_growth, rho_max, dual_lr
        self.policy_epochs, self.minibatch_size = policy_epochs, minibatch_size
        self.ilqr_iterations, self.first_ilqr_iterations = ilqr_iterations, first_ilqr_iterations
        self.dynamics_source, self.lg_samples, self.lg_noise = dynamics, lg_samples, lg_noise
        self.coupling = coupling
        self.augment_samples, self.augment_noise = augment_samples, augment_noise
        self.lg_tracking = lg_tracking
        self._lg_states: torch.Tensor | None = None  # (B, N, T, n): the last fit's sampled states
        self.generator = generator if generator is not None else torch.Generator().manual_seed(0)
        self.policy = policy_function(loss.actor_network)
        B, T, m = self.x0.shape[0], task.horizon, task.action_dim
        self.iteration = 0
        self.rho = rho_init
        self.multipliers = torch.zeros(B, T, m, dtype=torch.float64)
        self.U = task.initial_guess(self.x0, T).to(torch.float64)
        self.K = torch.zeros(B, T, m, task.state_dim, dtype=torch.float64)
        self.X = task.dynamics.rollout(self.x0, self.U)
        self.env_samples = 0
        self.model_steps = 0
        self.history: list[dict[str, float]] = []  # the caller's per-iteration diagnostics, checkpointed

    # ------------------------------------------------------------------ state (checkpoints)
    def state_dict(self) -> dict:
        return {
            "iteration": self.iteration,
            "rho": self.rho,
            "multipliers": self.multipliers,
            "U": self.U,
            "K": self.K,
            "X": self.X,
            "env_samples": self.env_samples,
            "model_steps": self.model_steps,
            "generator": self.generator.get_state(),
            "history": [dict(h) for h in self.history],
        }

    def load_state_dict(self, state: dict) -> None:
        self.iteration, self.rho = int(state["iteration"]), float(state["rho"])
        self.multipliers, self.U, self.K, self.X = state["multipliers"], state["U"], state["K"], state["X"]
        self.env_samples, self.model_steps = int(state["env_samples"]), int(state["model_steps"])
        self.generator.set_state(state["generator"])
        self.history = [dict(h) for h in state.get("history", [])]

    # ------------------------------------------------------------------ the three steps
    def _fit_lg(self) -> LinearGaussianDynamics:
        """Sample the current linear-Gaussian controller in the simulator; fit dynamics per condition."""
        B, N, T = self.x0.shape[0], self.lg_samples, self.task.horizon
        sim = self.task.dynamics
        x = self.x0.repeat_interleave(N, 0)
        Xbar, Ubar, K = (v.repeat_interleave(N, 0) for v in (self.X, self.U, self.K))
        xs, us = [x], []
        tracking = self.lg_tracking
        if tracking:  # the cost's curvature along the nominal trajectory, and no feedback before the first fit
            curvature = self._tracking_curvature()
            K = torch.zeros_like(K)
        for t in range(T):
            noise = self.lg_noise * torch.randn(B * N, self.task.action_dim, generator=self.generator, dtype=x.dtype)
            u = Ubar[:, t] + (K[:, t] @ (xs[-1] - Xbar[:, t]).unsqueeze(-1)).squeeze(-1) + noise
            u = torch.maximum(torch.minimum(u, self.task.control_high), self.task.control_low)
            us.append(u)
            xs.append(sim.step(xs[-1], u, t))
            if tracking and t + 1 < T:
                step = LinearGaussianDynamics.fit(
                    torch.stack(xs[-2:], 1).view(B, N, 2, -1), u.view(B, N, 1, -1), regularization=1e-6
                )
                gain = self._tracking_gain(step.A[:, 0], step.B[:, 0], *(c[:, t + 1] for c in curvature))
                K[:, t + 1] = gain.repeat_interleave(N, 0)
        self.env_samples += B * N * T
        X, U = torch.stack(xs, 1), torch.stack(us, 1)
        self._lg_states = X[:, :T].reshape(B, N, T, -1)
        return LinearGaussianDynamics.fit(X.view(B, N, T + 1, -1), U.view(B, N, T, -1), regularization=1e-6)

    def _tracking_curvature(self) -> tuple[torch.Tensor, torch.Tensor]:
        """``(l_xx, l_uu)`` of the task cost along the nominal trajectory, ``(B, T, ·, ·)``, made positive definite."""
        n = self.task.state_dim
        _, H = quadratize(self.task.cost.running, self.X[:, : self.task.horizon], self.U)

        def pd(M: torch.Tensor) -> torch.Tensor:
            w, V = torch.linalg.eigh(M)
            return V @ torch.diag_embed(w.clamp_min(1e-6)) @ V.transpose(-1, -2)

        return pd(H[..., :n, :n]), pd(H[..., n:, n:])

    @staticmethod
    def _tracking_gain(A: torch.Tensor, B: torch.Tensor, l_xx: torch.Tensor, l_uu: torch.Tensor) -> torch.Tensor:
        """The (near) infinite-horizon LQR gain of the frozen ``(A, B)`` on the cost ``xᵀ l_xx x + uᵀ l_uu u``:
        a 30-step backward Riccati pass, batched over conditions."""
        C, n, m, S = A.shape[0], A.shape[-1], B.shape[-1], 30
        rep = lambda v: v[:, None].expand(C, S, *v.shape[1:])  # noqa: E731
        gains = lqr_backward(
            rep(A),
            rep(B),
            A.new_zeros(C, S, n),
            A.new_zeros(C, S, m),
            rep(l_xx),
            rep(l_uu),
            A.new_zeros(C, S, m, n),
            A.new_zeros(C, n),
            l_xx,
            mu=1e-6,
            raise_on_failure=False,
        )
        return torch.where(gains.failed[:, None, None], torch.zeros_like(gains.K[:, 0]), gains.K[:, 0])

    def trajectory_step(self) -> ILQRResult:
        if self.coupling:
            cost = AugmentedLagrangianCost(
                self.task.cost, self.policy, self.task.observation, self.multipliers, self.rho
            )
        else:
            cost = self.task.cost
        if self.dynamics_source == "model":
            dynamics = self.task.dynamics
        else:  # derivatives from the regression, forward passes in the simulator (counted as env samples)
            dynamics = SampledDynamics(self.task.dynamics, self._fit_lg())
        iters = self.first_ilqr_iterations if self.iteration == 0 else self.ilqr_iterations
        solver = ILQR(
            dynamics,
            cost,
            max_iterations=iters,
            control_low=self.task.control_low,
            control_high=self.task.control_high,
            **self.task.ilqr_options,
        )
        res = solver.solve(self.x0, self.U)
        if self.dynamics_source == "lg":
            self.env_samples += dynamics.samples
        else:
            # line-search candidates stepped through the model (linearisation calls not counted)
            self.model_steps += int(res.iterations.sum()) * len(solver.step_sizes) * self.task.horizon
        self.X, self.U, self.K = res.X, res.U, res.K
        return res

    def _pairs(self) -> TensorDict:
        T = self.task.horizon
        X, U, lam = self.X[:, :T], self.U, self.multipliers
        if self.augment_samples > 0 and self.augment_noise > 0:
            k = self.augment_samples
            delta = self.augment_noise * torch.randn(k, *X.shape, generator=self.generator, dtype=X.dtype)
            u_aug = U + (self.K @ delta.unsqueeze(-1)).squeeze(-1)
            u_aug = torch.maximum(torch.minimum(u_aug, self.task.control_high), self.task.control_low)
            X = torch.cat([X[None], X + delta]).flatten(0, 1)
            U = torch.cat([U[None], u_aug]).flatten(0, 1)
            lam = lam.repeat(k + 1, 1, 1)
        obs = self.task.observation(X).float()
        return TensorDict(
            {"observation": obs, "action": U.float(), "lagrange_multiplier": lam.float()}, batch_size=X.shape[:2]
        ).reshape(-1)

    def policy_step(self) -> float:
        device = module_device(self.loss)
        data = to_device(self._pairs(), device)  # built on the CPU beside the trajectories, moved once per θ-step
        if self.iteration == 0:
            check_on_device(device, loss=self.loss, batch=data)
        for module in self.loss.actor_network.modules():
            if isinstance(module, ObservationStandardizer) and not bool(module.fitted):
                module.fit(data["observation"])
        self.loss.rho = self.rho
        n = data.shape[0]
        last = float("nan")
        for _ in range(self.policy_epochs):
            perm = to_device(torch.randperm(n, generator=self.generator), device)  # the CPU stream on every device
            for start in range(0, n, self.minibatch_size):
                out = self.loss(data[perm[start : start + self.minibatch_size]])
                self.optimizer.zero_grad()
                out["loss_gps"].backward()
                self.optimizer.step()
                last = out["loss_gps"].item()
        return last

    def residual(self) -> torch.Tensor:
        """``π_θ(o(x_t)) − u_t`` on the current trajectories, ``(B, T, m)``."""
        T = self.task.horizon
        with torch.no_grad():
            return self.policy(self.task.observation(self.X[:, :T])) - self.U

    def dual_step(self, residual: torch.Tensor) -> None:
        if not self.coupling:
            return
        alpha = self.rho if self.dual_lr is None else self.dual_lr
        self.multipliers = self.multipliers + alpha * residual

    def step(self) -> dict[str, float]:
        """One GPS iteration; returns its diagnostics."""
        res = self.trajectory_step()
        loss_value = self.policy_step()
        r = self.residual()
        norm = r.norm(dim=-1)
        self.dual_step(r)
        accepted = res.step_sizes[res.step_sizes > 0]
        diagnostics = {
            "cost": trajectory_cost(self.task.cost, self.X, self.U).mean().item(),
            "lagrangian": res.cost.mean().item(),
            "constraint_violation_mean": norm.mean().item(),
            "constraint_violation_max": norm.max().item(),
            "dual_norm": self.multipliers.norm(dim=-1).mean().item(),
            "rho": self.rho,
            "ilqr_iterations": res.iterations.float().mean().item(),
            "ilqr_step_size_mean": accepted.mean().item() if accepted.numel() else 0.0,
            "ilqr_accepted_fraction": (res.step_sizes > 0).float().mean().item() if res.step_sizes.numel() else 0.0,
            # median ‖K_t‖ of the τ-step's controller, the gains that label augmented pairs: the penalty's ρ I in
            # Q_uu shrinks them where ρ dwarfs the task's control curvature (Pendulum: ℓ_uu = 0.002)
            "feedback_gain_norm": self.K.flatten(-2).norm(dim=-1).median().item(),
            "loss_gps": loss_value,
            "env_samples": float(self.env_samples),
        }
        self.rho = min(self.rho * self.rho_growth, self.rho_max)
        self.iteration += 1
        return diagnostics


# ---------------------------------------------------------------------- evaluation on the env (true reward)
class GPSTrainer(Trainer):
    """The GPS loop: :meth:`GuidedPolicySearch.step` per iteration, then the hooks (evaluation of the policy alone
    every ``hooks.eval_interval`` iterations, TensorBoard, checkpoint).

    The iteration's counters, trajectories, multipliers and per-iteration diagnostics live in ``gps`` (its state
    is the ``gps`` checkpoint component); the trainer's own counters are rebuilt from it when :meth:`train` starts,
    so a checkpoint written before this trainer existed resumes. Each evaluation's return is also stored in that
    iteration's diagnostics as ``eval_return`` (summary ``history``). The caller evaluates the final policy itself
    (against the iLQR controller and a random policy), so :meth:`train` runs no final evaluation.

    Args:
        gps: the iteration, built from the task, the policy loss and its optimiser.

    Keyword Args:
        num_iterations: GPS iterations of the whole run (>= 1).
        total_frames: stop once ``gps.env_samples`` reached it (``dynamics="lg"``); ``None``: no cap.
        hooks: see :class:`~torchrl_irl.trainers.base.Trainer` (a step is one iteration).
    """

    unit = "iterations"

    def __init__(
        self,
        gps: GuidedPolicySearch,
        *,
        num_iterations: int,
        total_frames: int | None = None,
        hooks: TrainerHooks | None = None,
    ) -> None:
        if num_iterations < 1:
            raise ValueError(
                f"num_iterations: expected >= 1, got {num_iterations} (0 would report an untrained policy)."
            )
        super().__init__(hooks=hooks)
        self.gps, self.num_iterations, self.total_frames = gps, int(num_iterations), total_frames

    def _sync_state(self) -> None:
        st, history = self.state, self.gps.history
        st.step = int(self.gps.iteration)
        st.eval_curve = [
            [i + 1, float(h["eval_return"]), math.nan] for i, h in enumerate(history) if "eval_return" in h
        ]
        self._evaluated_at = st.eval_curve[-1][0] if st.eval_curve else None

    def evaluate(self, metrics: dict[str, float] | None = None) -> dict[str, float]:
        res = super().evaluate(metrics)
        if "eval/return" in res and self.gps.history:
            self.gps.history[-1]["eval_return"] = float(res["eval/return"])
            if metrics is not None:
                metrics["train/eval_return"] = float(res["eval/return"])
        return res

    def train(self) -> TrainResult:
        """Iterate from ``gps.iteration`` to ``num_iterations`` (or the ``total_frames`` cap)."""
        gps, st = self.gps, self.state
        self._sync_state()
        bar = tqdm(total=self.num_iterations, initial=st.step, disable=not self.hooks.progress, desc="gps")
        while gps.iteration < self.num_iterations:
            if self.total_frames is not None and gps.env_samples >= self.total_frames:
                logger.info(
                    "total_frames=%d reached after %d env samples: stopping.", self.total_frames, gps.env_samples
                )
                self._stop_reason = "total_frames"
                break
            previous = st.step
            diagnostics = gps.step()
            st.step = gps.iteration
            gps.history.append(diagnostics)
            metrics = {f"train/{k}": v for k, v in diagnostics.items()}
            stop = self.end_step(previous, metrics)
            bar.update(1)
            bar.set_postfix(cost=f"{diagnostics['cost']:.1f}", viol=f"{diagnostics['constraint_violation_mean']:.3g}")
            if stop:
                break
        bar.close()
        self._evaluated_at = st.step  # the final evaluation is the caller's (policy, iLQR, random)
        return self.finish()


def evaluate_policy(task: ControlTask, actor: TensorDictModule, seeds: list[int]) -> np.ndarray:
    """Env returns of the policy alone (no controller, no model), one episode per reset seed."""
    policy = policy_function(actor)
    env = task.make_env()
    low, high = task.control_low.numpy(), task.control_high.numpy()

    def act(obs, state, t):
        with torch.no_grad():
            a = policy(torch.as_tensor(obs, dtype=torch.float64)[None])[0].numpy()
        return np.clip(a, low, high)

    returns = np.array([task.run_episode(env, s, act) for s in seeds])
    env.close()
    return returns


def evaluate_ilqr(task: ControlTask, seeds: list[int], *, max_iterations: int = 100) -> tuple[np.ndarray, ILQRResult]:
    """Env returns of the iLQR feedback controller ``u = ū_t + K_t (x − x̄_t)`` optimised from each reset state."""
    x0 = task.initial_states(seeds)
    solver = ILQR(
        task.dynamics,
        task.cost,
        max_iterations=max_iterations,
        control_low=task.control_low,
        control_high=task.control_high,
        **task.ilqr_options,
    )
    res = solver.solve(x0, task.initial_guess(x0, task.horizon).to(torch.float64))
    env = task.make_env()
    low, high = task.control_low.numpy(), task.control_high.numpy()
    returns = []
    for b, s in enumerate(seeds):

        def act(obs, state, t, b=b):
            x = torch.as_tensor(state, dtype=torch.float64)
            u = res.U[b, t] + res.K[b, t] @ (x - res.X[b, t])
            return np.clip(u.numpy(), low, high)

        returns.append(task.run_episode(env, s, act))
    env.close()
    return np.array(returns), res


def evaluate_random(task: ControlTask, seeds: list[int], *, seed: int = 0) -> np.ndarray:
    """Env returns of a uniform random policy within the action bounds (the 0 of a normalised score)."""
    rng = np.random.default_rng(seed)
    env = task.make_env()
    low, high = task.control_low.numpy(), task.control_high.numpy()
    returns = np.array([task.run_episode(env, s, lambda o, st, t: rng.uniform(low, high)) for s in seeds])
    env.close()
    return returns
