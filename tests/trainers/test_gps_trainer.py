"""The GPS loop: the dual step drives the constraint violation down on a toy problem, and the seeded learning
check — the neural policy alone, from held-out initial states, reaches 0.9 of the iLQR controller on Pendulum."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
import torch
from tensordict.nn import TensorDictModule
from torch import nn

from torchrl_irl.control import QuadraticCost, TorchDynamics
from torchrl_irl.control.tasks import ControlTask, make_task
from torchrl_irl.eval import normalized_score
from torchrl_irl.objectives.gps import GPSPolicyLoss
from torchrl_irl.trainers.gps import GuidedPolicySearch, ObservationStandardizer, evaluate_ilqr, evaluate_policy

D = torch.float64


@pytest.fixture(autouse=True)
def _one_thread():
    n = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(n)


def _toy_task() -> ControlTask:
    """A double integrator with a time-invariant linear policy class: the finite-horizon LQR controller is
    time-varying, so π_θ(x_t) = u_t only holds once the trajectories bend towards the policy."""
    A = torch.tensor([[1.0, 0.1], [0.0, 1.0]], dtype=D)
    B = torch.tensor([[0.0], [0.1]], dtype=D)
    inf = torch.full((1,), float("inf"), dtype=D)
    return ControlTask(
        env_id="toy",
        horizon=20,
        dynamics=TorchDynamics(lambda x, u: x @ A.T + u @ B.T, 2, 1),
        cost=QuadraticCost(torch.eye(2, dtype=D), 0.1 * torch.eye(1, dtype=D), Q_final=10 * torch.eye(2, dtype=D)),
        observation=lambda x: x,
        get_state=None,
        initial_guess=lambda x0, T: x0.new_zeros(x0.shape[0], T, 1),
        control_low=-inf,
        control_high=inf,
    )


def _toy_run(dual_lr: float | None, iterations: int = 12) -> list[dict]:
    torch.manual_seed(0)
    task = _toy_task()
    actor = TensorDictModule(nn.Linear(2, 1, bias=False), in_keys=["observation"], out_keys=["action"])
    loss = GPSPolicyLoss(actor)
    x0 = torch.tensor([[1.0, 0.0], [-1.0, 1.0], [0.5, -1.0], [0.0, 2.0]], dtype=D)
    gps = GuidedPolicySearch(
        task,
        loss,
        torch.optim.Adam(loss.parameters(), lr=0.05),
        x0,
        rho_init=1.0,
        rho_growth=1.0,
        rho_max=1.0,
        dual_lr=dual_lr,
        policy_epochs=100,
        minibatch_size=80,
        ilqr_iterations=5,
        first_ilqr_iterations=5,
    )
    return [gps.step() for _ in range(iterations)]


def test_dual_step_reduces_the_constraint_violation():
    with_dual = _toy_run(dual_lr=None)
    penalty_only = _toy_run(dual_lr=0.0)
    v_dual = [d["constraint_violation_mean"] for d in with_dual]
    v_pen = [d["constraint_violation_mean"] for d in penalty_only]
    # same first iteration (λ = 0 in both); afterwards the multipliers pull τ and π_θ together
    assert v_dual[0] == pytest.approx(v_pen[0])
    assert v_dual[-1] < 0.25 * v_dual[0], v_dual
    assert v_dual[-1] < 0.25 * v_pen[-1], (v_dual[-1], v_pen[-1])
    assert with_dual[-1]["dual_norm"] > 0 and penalty_only[-1]["dual_norm"] == 0
    for d in with_dual:  # the diagnostics the issue asks for, every iteration
        for key in (
            "cost",
            "constraint_violation_mean",
            "constraint_violation_max",
            "dual_norm",
            "ilqr_iterations",
            "ilqr_step_size_mean",
        ):
            assert torch.isfinite(torch.tensor(d[key])), key


def test_gps_policy_reaches_ilqr_on_pendulum_from_held_out_states():
    torch.manual_seed(0)
    task = make_task("Pendulum-v1")
    net = nn.Sequential(nn.Linear(3, 64), nn.Tanh(), nn.Linear(64, 64), nn.Tanh(), nn.Linear(64, 1))
    actor = TensorDictModule(net, in_keys=["observation"], out_keys=["action"])
    loss = GPSPolicyLoss(actor)
    train_states = task.initial_states(list(range(12)))
    gps = GuidedPolicySearch(
        task,
        loss,
        torch.optim.Adam(loss.parameters(), lr=3e-3),
        train_states,
        policy_epochs=30,
        ilqr_iterations=5,
        first_ilqr_iterations=30,
    )
    history = [gps.step() for _ in range(4)]
    assert history[-1]["constraint_violation_mean"] < history[0]["constraint_violation_mean"]
    held_out = list(range(10_000, 10_008))
    policy_returns = evaluate_policy(task, actor, held_out)
    ilqr_returns, _ = evaluate_ilqr(task, held_out, max_iterations=30)
    meta = json.loads((Path(__file__).parents[2] / "assets/experts/Pendulum-v1/metadata.json").read_text())
    score = normalized_score(policy_returns.mean(), ilqr_returns.mean(), meta["random_return_mean"])
    assert score >= 0.9, (policy_returns.mean(), ilqr_returns.mean(), score)


def _lg_fit_error(exploration: str) -> float:
    """Median relative error of the fitted ``[A_t B_t]`` against Pendulum's autograd Jacobians along the
    energy-pumping guess (which ends held upright: unstable), for the first fit of a ``dynamics="lg"`` run."""
    task = make_task("Pendulum-v1", horizon=80)
    actor = TensorDictModule(nn.Linear(3, 1), in_keys=["observation"], out_keys=["action"])
    loss = GPSPolicyLoss(actor)
    gps = GuidedPolicySearch(
        task,
        loss,
        torch.optim.Adam(loss.parameters()),
        task.initial_states([0, 1, 2]),
        dynamics="lg",
        lg_samples=8,
        lg_tracking=exploration == "tracking",
        generator=torch.Generator().manual_seed(0),
    )
    fit = gps._fit_lg()
    F_x, F_u = task.dynamics.linearize(gps.X[:, : task.horizon], gps.U)
    true = torch.cat([F_x, F_u], -1)
    err = (torch.cat([fit.A, fit.B], -1) - true).flatten(-2).norm(dim=-1) / true.flatten(-2).norm(dim=-1)
    assert gps.env_samples == 3 * 8 * task.horizon  # every simulator step of the fit is counted
    return float(err.median())


def test_lg_tracking_exploration_keeps_the_fit_local():
    # open loop (no feedback before the first fit), the samples around the upright pendulum spread over the
    # state space and the linear fit is not the local dynamics; the frozen-time LQR of the fit so far keeps
    # them near the nominal trajectory
    open_loop, tracking = _lg_fit_error("controller"), _lg_fit_error("tracking")
    assert tracking < 0.25, tracking
    assert tracking < 0.5 * open_loop, (tracking, open_loop)


def test_lg_tracking_needs_fitted_dynamics():
    task = _toy_task()
    actor = TensorDictModule(nn.Linear(2, 1), in_keys=["observation"], out_keys=["action"])
    loss = GPSPolicyLoss(actor)
    with pytest.raises(ValueError, match="lg_tracking"):
        GuidedPolicySearch(
            task, loss, torch.optim.Adam(loss.parameters()), torch.zeros(1, 2, dtype=D), lg_tracking=True
        )


def _first_step_gain(coupling: bool, rho: float) -> float:
    task = _toy_task()
    torch.manual_seed(0)
    actor = TensorDictModule(nn.Linear(2, 1, bias=False), in_keys=["observation"], out_keys=["action"])
    loss = GPSPolicyLoss(actor)
    x0 = torch.tensor([[1.0, 0.0], [-1.0, 1.0], [0.5, -1.0], [0.0, 2.0]], dtype=D)
    gps = GuidedPolicySearch(
        task,
        loss,
        torch.optim.Adam(loss.parameters(), lr=0.05),
        x0,
        rho_init=rho,
        rho_max=rho,
        coupling=coupling,
        policy_epochs=1,
        first_ilqr_iterations=5,
    )
    return gps.step()["feedback_gain_norm"]


def test_penalty_shrinks_the_feedback_gains_when_rho_dwarfs_the_control_cost():
    # the penalty ρ/2‖π_θ(x) − u‖² adds ρ I to Q_uu: with ρ = 100 · ℓ_uu (toy: R = 0.1) the τ-step's gains K_t —
    # the labels of augmented pairs — collapse, with ρ = ℓ_uu / 100 they stay those of the task cost (the measured
    # cause of pendulum_lg_tracking's shortfall, fixed by pendulum_lg_rho_schedule's weak start, benchmarks/gps.py)
    task_gain = _first_step_gain(coupling=False, rho=1.0)
    assert task_gain > 0.5, task_gain
    assert _first_step_gain(coupling=True, rho=10.0) < 0.5 * task_gain
    assert _first_step_gain(coupling=True, rho=1e-3) == pytest.approx(task_gain, rel=0.05)


def test_gps_with_fitted_lg_dynamics_reaches_ilqr_on_pendulum_from_held_out_states():
    # the fitted-dynamics path end to end (benchmarks/gps.py's pendulum_lg_rho_schedule, smaller): tracked LG
    # rollouts, iLQR on the fit's derivatives, the coupling started weak. Measured 0.999 here (0.99-1.00 at full
    # size); at this small size rho_init=1 still scores 0.91, so the schedule's own check is the gain test above
    seed = 0
    torch.manual_seed(seed)
    task = make_task("Pendulum-v1")
    net = nn.Sequential(
        ObservationStandardizer(3), nn.Linear(3, 64), nn.Tanh(), nn.Linear(64, 64), nn.Tanh(), nn.Linear(64, 1)
    )
    actor = TensorDictModule(net, in_keys=["observation"], out_keys=["action"])
    loss = GPSPolicyLoss(actor)
    gps = GuidedPolicySearch(
        task,
        loss,
        torch.optim.Adam(loss.parameters(), lr=3e-3),
        task.initial_states(list(range(8))),
        rho_init=0.01,
        rho_growth=3.0,
        policy_epochs=15,
        ilqr_iterations=2,
        first_ilqr_iterations=2,
        dynamics="lg",
        lg_samples=6,
        lg_tracking=True,
        augment_samples=4,
        augment_noise=0.05,
        generator=torch.Generator().manual_seed(seed),
    )
    history = [gps.step() for _ in range(2)]
    assert history[-1]["env_samples"] >= 2 * 8 * 6 * task.horizon  # every fit rollout step counted (+ line searches)
    held_out = list(range(10_000, 10_008))
    policy_returns = evaluate_policy(task, actor, held_out)
    ilqr_returns, _ = evaluate_ilqr(task, held_out, max_iterations=30)
    meta = json.loads((Path(__file__).parents[2] / "assets/experts/Pendulum-v1/metadata.json").read_text())
    score = normalized_score(policy_returns.mean(), ilqr_returns.mean(), meta["random_return_mean"])
    assert score >= 0.9, (policy_returns.mean(), ilqr_returns.mean(), score)
