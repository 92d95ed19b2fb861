r"""Guided Cost Learning with the trajectory-optimising sampler: iLQR on the learned cost, linear-Gaussian samples.

Finn, Levine & Abbeel (2016), "Guided Cost Learning", arXiv:1603.00448, Algorithm 1 as written (line 6: "update
q_k(τ) using D_traj (trajectory optimization)"), beside ``recipes/gcl``'s PPO/TRPO sampler. One iteration::

    c_θ (float64 copy) ──▶ iLQR from each of C initial conditions, warm-started at the last controls,
                           quadratic expansion of c_θ(x, u) by autograd through the cost network
                       ──▶ q_k,c(u_t|x_t) = N(ū_t + K_t (x_t − x̄_t), temperature · Q_uu,t⁻¹)   (maxent_controller)
                       ──▶ N rollouts per condition in the real env (the env samples counted)
                       ──▶ ControllerBank: D_samp ∪ D_traj, exact log q under every past controller set
                       ──▶ GCLCostUpdate.cost_steps(): Algorithm 2, unchanged

Dynamics (:func:`ilqr_task`): ``Pendulum-v1``'s analytic torch model (derivatives by autograd) and, for MuJoCo
tasks, MuJoCo finite differences (:class:`~torchrl_irl.control.dynamics.MujocoDynamics`); model steps (line
searches, finite differences) are counted apart from env samples. The initial controls (Algorithm 1, line 1,
"from demonstrations"): the BC fit of the demos rolled through the model (``init="bc"``), or zeros.

The policy returned is the iLQR controller itself: at evaluation, iLQR plans on the final learned cost from each
evaluation reset state (same warm start: the BC rollout) and its feedback law ``ū_t + K_t (x_t − x̄_t)`` is run
in the env on the true reward (:func:`evaluate_planner`). No neural policy is fitted.

Checkpoints: :class:`ILQRSampler` (warm start, initial guess, call count, noise generator),
:class:`~torchrl_irl.trainers.gcl_controllers.ControllerBank` (every trajectory and controller set, the log q
tables) and :class:`GCLILQRState` (counters, curve) have ``state_dict`` / ``load_state_dict``; with the cost
network, its optimiser and the cost update's generator they are all a run needs to continue bit for bit
(``recipes/gcl_ilqr``, ``resume=true``). The loop is :class:`GCLILQRTrainer`.
"""

from __future__ import annotations

import copy
import logging
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import numpy as np
import torch
from tensordict import TensorDict, TensorDictBase
from tensordict.nn import ProbabilisticTensorDictSequential
from torchrl.envs.utils import ExplorationType, set_exploration_type
from tqdm import tqdm

from torchrl_irl.control.ilqr import ILQRResult, TrajectoryCost
from torchrl_irl.control.lg_controller import ConvexifiedILQR, LinearGaussianController, maxent_controller
from torchrl_irl.control.tasks import ControlTask, make_task
from torchrl_irl.data import num_episodes
from torchrl_irl.data.demos import EPISODE_KEY
from torchrl_irl.envs import NORM_KEY, ObsNormStats
from torchrl_irl.metrics import collect_random_transitions, reward_fn_from_module, reward_recovery
from torchrl_irl.rewards.cost import CostNetwork
from torchrl_irl.trainers.adversarial import check_fixed_horizon
from torchrl_irl.trainers.base import Trainer, TrainerHooks, TrainerState, TrainResult
from torchrl_irl.trainers.gcl import GCLCostUpdate
from torchrl_irl.trainers.gcl_controllers import STATE_KEY, ControllerBank

logger = logging.getLogger(__name__)

__all__ = [
    "ILQR_ENVS",
    "GCLILQRState",
    "GCLILQRTrainer",
    "ILQRSampler",
    "cost_reward_recovery",
    "heldout_episodes",
    "LearnedCost",
    "evaluate_actor",
    "evaluate_planner",
    "ilqr_task",
    "run_gcl_ilqr",
    "state_from_observation",
]

#: env ids with a dynamics source for ``sampler=ilqr`` and the state dimensions that are angles.
ILQR_ENVS = {"Pendulum-v1": (0,), "InvertedPendulum-v5": ()}


def heldout_episodes(demos: TensorDictBase, num_demos: int, heldout_demos: int, env_id: str) -> TensorDictBase | None:
    """The last ``heldout_demos`` episodes of ``demos`` (never trained on: the first ``num_demos`` train), or None.

    Raises:
        ValueError: the two counts overlap (their sum exceeds the episodes there are).
    """
    available = num_episodes(demos)
    if num_demos + heldout_demos > available:
        raise ValueError(
            f"num_demos ({num_demos}) + heldout_demos ({heldout_demos}) exceeds the {available} shipped episodes of "
            f"{env_id}; held-out episodes must never be trained on. Lower one of them."
        )
    if not heldout_demos:
        return None
    ids = torch.unique(demos[EPISODE_KEY])
    return demos[torch.isin(demos[EPISODE_KEY], ids[available - heldout_demos :])]


def cost_reward_recovery(
    cost: CostNetwork,
    obs_norm: ObsNormStats,
    env_id: str,
    heldout: TensorDictBase | None,
    random_episodes: int,
    seed: int,
    allow_variable_horizon: bool,
    horizon: int,
) -> dict[str, float]:
    """Pearson/Spearman of −c_θ vs the env reward on held-out expert and ``random_episodes`` random episodes
    (collected with ``seed``; never trained on). With ``allow_variable_horizon`` the episode returns run over the
    same ``horizon`` steps as the cost loss's trajectories (absorbing steps priced by the learned cost)."""
    sources = {}
    if heldout is not None:
        sources["expert"] = obs_norm.apply(heldout.clone())
    if random_episodes:
        sources["random"] = obs_norm.apply(collect_random_transitions(env_id, random_episodes, seed=seed))
    if not sources:
        return {}
    absorbing = {"absorbing_reward": -float(cost.absorbing_cost), "horizon": horizon} if allow_variable_horizon else {}
    return reward_recovery(reward_fn_from_module(cost, "cost", transform=lambda c: -c), sources, **absorbing)


def check_ilqr_env(env_id: str) -> None:
    """Raise unless ``env_id`` has a dynamics source for the iLQR sampler (naming the ones that do)."""
    if env_id not in ILQR_ENVS:
        raise ValueError(
            f"env: {env_id!r} has no dynamics source for iLQR (recipes/gcl_ilqr). Known: Pendulum-v1 (analytic torch "
            "model) and InvertedPendulum-v5 (MuJoCo finite differences). Use recipes/gcl (the policy-gradient "
            "sampler, policy_optimizer=ppo|trpo) for this env."
        )


def ilqr_task(env_id: str, horizon: int) -> ControlTask:
    """The dynamics, observation map and state access of ``env_id`` (its task cost is *not* used)."""
    check_ilqr_env(env_id)
    return make_task(env_id, horizon=horizon, initial_guess="zeros")


def state_from_observation(env_id: str, observation: torch.Tensor) -> torch.Tensor:
    """The simulator state of observations: Pendulum ``(cos θ, sin θ, θ̇) → (θ, θ̇)`` (θ in (−π, π]);
    InvertedPendulum's observation is its state ``(qpos, qvel)``."""
    check_ilqr_env(env_id)
    if env_id == "Pendulum-v1":
        return torch.stack([torch.atan2(observation[..., 1], observation[..., 0]), observation[..., 2]], -1)
    return observation.clone()


class LearnedCost:
    """The learned per-step cost ``c_θ(x, u)`` as an iLQR :class:`~torchrl_irl.control.ilqr.TrajectoryCost` on states.

    ``running(x, u) = c_θ((o(x) − loc) / scale, u)``: the env's observation of the state ``o`` (torch, so the
    expansion differentiates through it), the frozen normaliser the cost network was trained on, and a float64
    copy of the network with gradients off (a snapshot: later cost steps do not change it). No terminal cost.
    """

    def __init__(
        self, cost: CostNetwork, observation: Callable[[torch.Tensor], torch.Tensor], obs_norm: ObsNormStats
    ) -> None:
        self.net = copy.deepcopy(cost).double()
        for p in self.net.parameters():
            p.requires_grad_(False)
        self.observation = observation
        self.loc, self.scale = obs_norm.loc.double(), obs_norm.scale.double()

    def running(self, x: torch.Tensor, u: torch.Tensor) -> torch.Tensor:
        obs = (self.observation(x) - self.loc) / self.scale
        return self.net.step_cost(obs, u).squeeze(-1)

    def final(self, x: torch.Tensor) -> torch.Tensor:
        return x.new_zeros(x.shape[:-1])


def bc_rollout_guess(
    task: ControlTask, actor: ProbabilisticTensorDictSequential, obs_norm: ObsNormStats
) -> Callable[[torch.Tensor, int], torch.Tensor]:
    """iLQR's initial controls from demonstrations: the deterministic BC policy rolled through the model."""

    @torch.no_grad()
    def guess(x0: torch.Tensor, T: int) -> torch.Tensor:
        x, us = x0, []
        with set_exploration_type(ExplorationType.DETERMINISTIC):
            for t in range(T):
                obs = ((task.observation(x) - obs_norm.loc.double()) / obs_norm.scale.double()).float()
                u = actor(TensorDict({NORM_KEY: obs}, batch_size=[x.shape[0]]))["action"].double()
                u = torch.maximum(torch.minimum(u, task.control_high), task.control_low)
                us.append(u)
                x = task.dynamics.step(x, u, t)
        return torch.stack(us, 1)

    return guess


def zeros_guess(task: ControlTask) -> Callable[[torch.Tensor, int], torch.Tensor]:
    return lambda x0, T: x0.new_zeros(x0.shape[0], T, task.action_dim)


@dataclass
class GCLILQRState(TrainerState):
    """Counters and curves of a run: ``step`` counts real env samples (also :attr:`env_steps`); ``model_steps``
    iLQR's model steps; ``history`` one row of diagnostics per iteration."""

    iteration: int = 0
    model_steps: int = 0
    history: list[dict[str, float]] = field(default_factory=list)

    @property
    def env_steps(self) -> int:
        return self.step

    @env_steps.setter
    def env_steps(self, value: int) -> None:
        self.step = int(value)

    def state_dict(self) -> dict:
        out = super().state_dict()
        out["history"] = [dict(h) for h in self.history]
        return out

    def load_state_dict(self, state: dict) -> None:
        if "step" not in state and "env_steps" in state:  # a checkpoint written before the trainer protocol
            state = {**state, "step": state["env_steps"]}
        super().load_state_dict(state)
        self.iteration, self.model_steps = int(self.iteration), int(self.model_steps)
        self.wall_time_s = float(self.wall_time_s)
        self.history = [dict(h) for h in self.history]


class ILQRSampler:
    """The sampler ``q_k``: iLQR on the current learned cost from ``C`` fixed initial conditions, then linear-Gaussian
    rollouts in the env (see the module docstring).

    Args:
        task: dynamics, observation map, state access, bounds (:func:`ilqr_task`).
        condition_seeds: env reset seeds of the ``C`` initial conditions.
        initial_guess: ``(x0 (C, n), T) -> U (C, T, m)``, the first iteration's controls.
        obs_norm: the frozen observation normaliser (the cost network's input).

    Keyword Args:
        samples_per_condition: rollouts per condition per iteration.
        iterations, first_iterations: iLQR iterations per GCL iteration (warm-started) and on the first.
        temperature, max_variance: of :func:`~torchrl_irl.control.lg_controller.maxent_controller`.
        generator: seeds the controllers' noise.
    """

    def __init__(
        self,
        task: ControlTask,
        condition_seeds: Sequence[int],
        initial_guess: Callable[[torch.Tensor, int], torch.Tensor],
        obs_norm: ObsNormStats,
        *,
        samples_per_condition: int,
        iterations: int,
        first_iterations: int,
        temperature: float,
        max_variance: float | None,
        generator: torch.Generator,
    ) -> None:
        if samples_per_condition < 1 or not condition_seeds:
            raise ValueError(
                f"ilqr_conditions / ilqr_samples_per_condition: expected >= 1 each, got {len(condition_seeds)} and "
                f"{samples_per_condition}."
            )
        self.task, self.obs_norm = task, obs_norm
        self.seeds = [int(s) for s in condition_seeds]
        self.x0 = task.initial_states(self.seeds)
        self.U0 = initial_guess(self.x0, task.horizon).to(torch.float64)
        self.U = self.U0.clone()
        self.samples_per_condition = int(samples_per_condition)
        self.iterations, self.first_iterations = int(iterations), int(first_iterations)
        self.temperature, self.max_variance = float(temperature), max_variance
        self.generator = generator
        self.wrap = ILQR_ENVS[task.env_id]
        self.envs = [task.make_env() for _ in range(len(self.seeds) * self.samples_per_condition)]
        self.calls = 0
        self.restarts_taken = 0

    def state_dict(self) -> dict:
        """What the next :meth:`plan` and :meth:`sample` depend on: the warm start, the initial guess, the call
        count and the noise generator (the envs are reset with fixed seeds on every rollout)."""
        return {
            "U": self.U,
            "U0": self.U0,
            "calls": self.calls,
            "restarts_taken": self.restarts_taken,
            "generator": self.generator.get_state(),
        }

    def load_state_dict(self, state: dict) -> None:
        if tuple(state["U"].shape) != tuple(self.U.shape):
            raise ValueError(
                f"ILQRSampler.load_state_dict: the checkpoint's controls have shape {tuple(state['U'].shape)}, this "
                f"sampler's {tuple(self.U.shape)} (conditions, horizon, action dim); resume with the same settings."
            )
        self.U, self.U0 = state["U"], state["U0"]
        self.calls, self.restarts_taken = int(state["calls"]), int(state["restarts_taken"])
        self.generator.set_state(state["generator"])

    def plan(self, cost: LearnedCost) -> tuple[ILQRResult, LinearGaussianController, int]:
        """iLQR from the conditions on ``cost``; returns the solution, its controllers and the model steps used.

        After the first iteration two starts are optimised in one batch, the last controls (warm start) and the
        initial guess, and each condition keeps the one of lower learned cost: a warm start alone can stay in the
        basin of a cost that the last cost steps have since raised.
        """
        C = len(self.seeds)
        restart = self.calls > 0
        x0 = torch.cat([self.x0, self.x0]) if restart else self.x0
        U = torch.cat([self.U, self.U0]) if restart else self.U
        solver = ConvexifiedILQR(
            self.task.dynamics,
            cost,
            max_iterations=self.first_iterations if self.calls == 0 else self.iterations,
            control_low=self.task.control_low,
            control_high=self.task.control_high,
            **self.task.ilqr_options,
        )
        res = solver.solve(x0, U)
        model_steps = int(res.iterations.sum() + x0.shape[0]) * len(solver.step_sizes) * self.task.horizon
        if restart:
            pick = torch.where(res.cost[C:] < res.cost[:C], torch.arange(C) + C, torch.arange(C))
            res = _select(res, pick)
            self.restarts_taken = int((pick >= C).sum())
        ctrl = maxent_controller(
            solver, res, temperature=self.temperature, max_variance=self.max_variance, wrap=self.wrap
        )
        self.U = res.U
        self.calls += 1
        return res, ctrl, model_steps

    @torch.no_grad()
    def sample(self, controller: LinearGaussianController) -> tuple[TensorDict, torch.Tensor, int, np.ndarray]:
        """``samples_per_condition`` rollouts of every condition's controller in the env, all in lockstep.

        Returns the trajectories ``[C·N, H]`` (``observation_norm``, ``action`` -- the sampled ``u_t`` whose density
        is recorded; the env receives it clipped to the action bounds --, ``state``, ``mask``, ``absorbing``), the
        termination flags ``[C·N]``, the env steps taken and the env returns (diagnostics only, never learned on).
        """
        task, N, H = self.task, self.samples_per_condition, self.task.horizon
        cond = torch.arange(len(self.seeds)).repeat_interleave(N)
        B = cond.numel()
        states, obs = [], []
        for env, c in zip(self.envs, cond.tolist(), strict=True):
            o, _ = env.reset(seed=self.seeds[c])
            obs.append(o)
            states.append(task.get_state(env))
        x = torch.as_tensor(np.stack(states), dtype=torch.float64)
        o = torch.as_tensor(np.stack(obs), dtype=torch.float64)
        alive = torch.ones(B, dtype=torch.bool)
        length = torch.full((B,), H, dtype=torch.int64)
        terminated = torch.zeros(B, dtype=torch.bool)
        returns = np.zeros(B)
        X = torch.zeros(B, H, task.state_dim, dtype=torch.float64)
        OB = torch.zeros(B, H, o.shape[-1], dtype=torch.float64)
        U = torch.zeros(B, H, task.action_dim, dtype=torch.float64)
        low, high = task.control_low.numpy(), task.control_high.numpy()
        steps = 0
        for t in range(H):
            u = controller.sample(x, t, cond, self.generator)
            X[:, t], OB[:, t], U[:, t] = x, o, u
            for b in torch.nonzero(alive).squeeze(-1).tolist():
                env = self.envs[b]
                ob, r, term, trunc, _ = env.step(np.clip(u[b].numpy(), low, high))
                steps += 1
                returns[b] += float(r)
                o[b] = torch.as_tensor(ob, dtype=torch.float64)
                x[b] = torch.as_tensor(task.get_state(env), dtype=torch.float64)
                if term and t + 1 < H:
                    alive[b], terminated[b], length[b] = False, True, t + 1
            if not alive.any():
                break
        real = torch.arange(H)[None] < length[:, None]
        norm = (OB - self.obs_norm.loc.double()) / self.obs_norm.scale.double()
        traj = TensorDict(
            {
                NORM_KEY: torch.where(real[..., None], norm, torch.zeros_like(norm)).float(),
                "action": torch.where(real[..., None], U, torch.zeros_like(U)).float(),
                STATE_KEY: torch.where(real[..., None], X, torch.zeros_like(X)).float(),
                "mask": real | terminated[:, None],
                "absorbing": ~real & terminated[:, None],
            },
            batch_size=[B, H],
        )
        return traj, terminated, steps, returns

    def close(self) -> None:
        for env in self.envs:
            env.close()


def _select(res: ILQRResult, idx: torch.Tensor) -> ILQRResult:
    """The rows ``idx`` of a batched iLQR solution."""
    return ILQRResult(
        X=res.X[idx],
        U=res.U[idx],
        K=res.K[idx],
        k=res.k[idx],
        cost=res.cost[idx],
        initial_cost=res.initial_cost[idx],
        costs=res.costs[:, idx],
        step_sizes=res.step_sizes[:, idx],
        iterations=res.iterations[idx],
        converged=res.converged[idx],
        mu=res.mu[idx],
    )


def evaluate_planner(
    task: ControlTask,
    cost: TrajectoryCost,
    seeds: Sequence[int],
    initial_guess: Callable[[torch.Tensor, int], torch.Tensor],
    *,
    iterations: int,
) -> tuple[np.ndarray, ILQRResult]:
    """Env returns (true reward) of the iLQR feedback controller planned on ``cost`` (the learned one, or for
    reference the task's own) from each reset state.

    ``task.horizon`` should be the env's own episode length (the expert's returns are over it).
    """
    x0 = task.initial_states(list(seeds))
    solver = ConvexifiedILQR(
        task.dynamics,
        cost,
        max_iterations=iterations,
        control_low=task.control_low,
        control_high=task.control_high,
        **task.ilqr_options,
    )
    res = solver.solve(x0, initial_guess(x0, task.horizon).to(torch.float64))
    m = task.action_dim
    unit = torch.eye(m, dtype=torch.float64).expand(*res.U.shape[:2], m, m).clone()  # only the mean is used
    ctrl = LinearGaussianController(res.X, res.U, res.K, unit, ILQR_ENVS[task.env_id])
    env = task.make_env()
    low, high = task.control_low.numpy(), task.control_high.numpy()
    returns = []
    for b, s in enumerate(seeds):

        def act(obs: np.ndarray, state: np.ndarray, t: int, b: int = b) -> np.ndarray:
            x = torch.as_tensor(state, dtype=torch.float64)
            u = ctrl.mean(x[None], min(t, task.horizon - 1), [b])[0]
            return np.clip(u.numpy(), low, high)

        returns.append(task.run_episode(env, s, act))
    env.close()
    return np.asarray(returns), res


@torch.no_grad()
def evaluate_actor(
    task: ControlTask, actor: ProbabilisticTensorDictSequential, obs_norm: ObsNormStats, seeds: Sequence[int]
) -> np.ndarray:
    """Env returns (true reward) of a policy reading ``observation_norm``, deterministic, one episode per seed.

    The recipe scores the BC fit of the demos with it: the initial controls' source, the floor iLQR must beat.
    """
    env = task.make_env()
    low, high = task.control_low.numpy(), task.control_high.numpy()
    returns = []
    with set_exploration_type(ExplorationType.DETERMINISTIC):
        for s in seeds:
            obs, _ = env.reset(seed=int(s))
            total, done = 0.0, False
            while not done:
                norm = ((torch.as_tensor(obs, dtype=torch.float32) - obs_norm.loc) / obs_norm.scale)[None]
                u = actor(TensorDict({NORM_KEY: norm}, batch_size=[1]))["action"][0].double().numpy()
                obs, reward, terminated, truncated, _ = env.step(np.clip(u, low, high))
                total += float(reward)
                done = terminated or truncated
            returns.append(total)
    env.close()
    return np.asarray(returns)


class GCLILQRTrainer(Trainer):
    """Algorithm 1 with the iLQR sampler until ``total_frames`` env samples (see the module docstring).

    One step is one GCL iteration: plan on ``c_θ`` → sample the controllers in the env → ``D_samp ∪ D_traj`` →
    the cost steps; then the hooks (TensorBoard, checkpoint: a pending SIGTERM/SIGINT stops after the iteration in
    progress). The policy is the iLQR controller planned on the final cost, evaluated by the caller
    (:func:`evaluate_planner`), so ``hooks.evaluate`` is usually ``None``.

    Args:
        sampler: the iLQR sampler (its ``task`` and ``obs_norm`` price the cost's inputs).
        bank: ``D_samp`` over controller sets (also the cost update's).
        cost_update: GCL's cost step (:class:`~torchrl_irl.trainers.gcl.GCLCostUpdate`, no assembler).
        cost: the learned cost network.

    Keyword Args:
        total_frames: env samples of the whole run.
        allow_variable_horizon: accept terminations in the sampler's rollouts (absorbing steps of learned cost).
        hooks, state: see :class:`~torchrl_irl.trainers.base.Trainer`; ``state`` a :class:`GCLILQRState`.
    """

    unit = "env steps"

    def __init__(
        self,
        sampler: ILQRSampler,
        bank: ControllerBank,
        cost_update: GCLCostUpdate,
        cost: CostNetwork,
        *,
        total_frames: int,
        allow_variable_horizon: bool = False,
        hooks: TrainerHooks | None = None,
        state: GCLILQRState | None = None,
    ) -> None:
        super().__init__(hooks=hooks, state=state if state is not None else GCLILQRState())
        self.sampler, self.bank, self.cost_update, self.cost = sampler, bank, cost_update, cost
        self.total_frames, self.allow_variable_horizon = int(total_frames), bool(allow_variable_horizon)

    def train(self) -> TrainResult:
        """Iterate until ``total_frames`` env samples (the caller closes the sampler's envs)."""
        st = self.state
        bar = tqdm(total=self.total_frames, initial=st.step, desc="GCL (iLQR sampler)", disable=not self.hooks.progress)
        while st.step < self.total_frames:
            previous = st.step
            metrics, steps = self._iteration()
            bar.update(steps)
            logger.info(
                "GCL-iLQR iteration %d: %d env steps, learned cost %.2f, sample return (env) %.1f, ess %.1f",
                st.iteration,
                st.step,
                metrics["ilqr/learned_cost"],
                metrics["train/episode_return"],
                metrics.get("cost/ess", math.nan),
            )
            st.history.append({"iteration": st.iteration, **metrics})
            if self.end_step(previous, metrics):
                break
        bar.close()
        return self.finish()

    def _iteration(self) -> tuple[dict[str, float], int]:
        st, sampler = self.state, self.sampler
        res, ctrl, model_steps = sampler.plan(LearnedCost(self.cost, sampler.task.observation, sampler.obs_norm))
        traj, terminated, steps, returns = sampler.sample(ctrl)
        check_fixed_horizon(
            terminated, where="iLQR sampler rollouts", allow_variable_horizon=self.allow_variable_horizon
        )
        self.bank.register_controller(ctrl)
        self.bank.extend(traj, terminated)
        metrics = self.cost_update.cost_steps()
        st.step += steps
        st.model_steps += model_steps
        st.iteration += 1
        accepted = res.step_sizes[res.step_sizes > 0]
        std = torch.sqrt(torch.diagonal(ctrl.cov, dim1=-2, dim2=-1))
        metrics.update(
            {
                "ilqr/learned_cost": float(res.cost.mean()),
                "ilqr/learned_cost_decrease": float((res.initial_cost - res.cost).mean()),
                "ilqr/iterations": float(res.iterations.float().mean()),
                "ilqr/converged_fraction": float(res.converged.float().mean()),
                "ilqr/step_size_mean": float(accepted.mean()) if accepted.numel() else 0.0,
                "ilqr/mu": float(res.mu.mean()),
                "ilqr/restarts_taken": float(sampler.restarts_taken),
                "sampler/action_std_mean": float(std.mean()),
                "sampler/action_std_max": float(std.max()),
                "train/episode_return": float(np.mean(returns)),
                "env_steps": float(st.step),
                "model_steps": float(st.model_steps),
            }
        )
        return metrics, steps


def run_gcl_ilqr(
    sampler: ILQRSampler,
    bank: ControllerBank,
    cost_update: GCLCostUpdate,
    cost: CostNetwork,
    *,
    total_frames: int,
    allow_variable_horizon: bool,
    log: Callable[[dict[str, float], int], None],
    progress: bool = True,
    state: GCLILQRState | None = None,
    checkpoint: Callable[[int], object] | None = None,
) -> GCLILQRState:
    """:class:`GCLILQRTrainer` called the way ``recipes/gcl``'s ``sampler=ilqr`` branch did; that branch moves to
    ``recipes/gcl_ilqr`` (which uses the trainer), and this function goes with it."""
    hooks = TrainerHooks(log=log, checkpoint=checkpoint, progress=progress)
    trainer = GCLILQRTrainer(
        sampler, bank, cost_update, cost, total_frames=total_frames, allow_variable_horizon=allow_variable_horizon,
        hooks=hooks, state=state,
    )  # fmt: skip
    trainer.train()
    return trainer.state
