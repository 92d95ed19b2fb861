"""The three dynamics sources: the torch Pendulum model equals gymnasium's, MuJoCo's finite differences equal
analytic derivatives, MuJoCo stepping equals the env's, fitted linear-Gaussian dynamics recover a known system."""

from __future__ import annotations

import gymnasium as gym
import mujoco
import numpy as np
import pytest
import torch

from torchrl_irl.control import LinearGaussianDynamics, MujocoDynamics, PendulumDynamics, ReacherCost

D = torch.float64

_PENDULUM_XML = """
<mujoco>
  <option timestep="0.01" integrator="Euler" gravity="0 0 -9.81"/>
  <worldbody>
    <body>
      <joint name="hinge" type="hinge" axis="0 1 0" damping="0.1"/>
      <inertial pos="0 0 -0.5" mass="2.0" diaginertia="0.01 0.01 0.01"/>
    </body>
  </worldbody>
  <actuator><motor joint="hinge" gear="1.5"/></actuator>
</mujoco>
"""


def _analytic_pendulum(x, u, dt=0.01, steps=3):
    """MuJoCo's semi-implicit Euler by hand: I q̈ = 1.5 u − m g l sin q − 0.1 q̇, I = m l² + 0.01, with the joint
    damping integrated implicitly as MuJoCo's Euler does: (I + dt · 0.1) q̈ = 1.5 u − m g l sin q − 0.1 q̇."""
    inertia = 2.0 * 0.25 + 0.01
    q, v = x[..., 0], x[..., 1]
    for _ in range(steps):
        v = v + dt * (1.5 * u[..., 0] - 2.0 * 9.81 * 0.5 * torch.sin(q) - 0.1 * v) / (inertia + dt * 0.1)
        q = q + dt * v
    return torch.stack([q, v], -1)


def test_pendulum_model_matches_gymnasium_exactly():
    env = gym.make("Pendulum-v1")
    env.reset(seed=0)
    dyn = PendulumDynamics()
    rng = np.random.default_rng(0)
    for t in range(100):
        x = torch.as_tensor(env.unwrapped.state, dtype=D)[None]
        u = rng.uniform(-3, 3, size=1)  # beyond the torque limit: both clip
        obs, *_ = env.step(u)
        x_next = dyn.step(x, torch.as_tensor(u, dtype=D)[None], t)
        np.testing.assert_allclose(x_next[0].numpy(), env.unwrapped.state, rtol=0, atol=1e-12)
        np.testing.assert_allclose(PendulumDynamics.observation(x_next)[0].numpy(), obs, atol=1e-6)


def test_mujoco_finite_differences_match_analytic_derivatives_over_frame_skip():
    dyn = MujocoDynamics(mujoco.MjModel.from_xml_string(_PENDULUM_XML), frame_skip=3)
    g = torch.Generator().manual_seed(0)
    X, U = torch.randn(2, 4, 2, generator=g, dtype=D), torch.randn(2, 4, 1, generator=g, dtype=D)
    F_x, F_u = dyn.linearize(X, U)
    ref_x, ref_u = torch.func.vmap(torch.func.jacrev(_analytic_pendulum, argnums=(0, 1)))(
        X.reshape(-1, 2), U.reshape(-1, 1)
    )
    torch.testing.assert_close(F_x, ref_x.reshape(2, 4, 2, 2), rtol=1e-5, atol=1e-7)
    torch.testing.assert_close(F_u, ref_u.reshape(2, 4, 2, 1), rtol=1e-5, atol=1e-7)
    torch.testing.assert_close(
        dyn.step(X[:, 0], U[:, 0], 0), _analytic_pendulum(X[:, 0], U[:, 0]), rtol=1e-10, atol=1e-12
    )


def test_whole_step_finite_differences_match_transition_fd():
    """``step_fd`` (the RK4 fallback) and chained ``mjd_transitionFD`` agree on the Euler model."""
    model = mujoco.MjModel.from_xml_string(_PENDULUM_XML)
    g = torch.Generator().manual_seed(1)
    X, U = torch.randn(3, 2, generator=g, dtype=D), torch.randn(3, 1, generator=g, dtype=D)
    a = MujocoDynamics(model, 3, method="transition_fd").linearize(X, U)
    b = MujocoDynamics(model, 3, method="step_fd", eps=1e-5).linearize(X, U)
    for p, q in zip(a, b, strict=True):
        torch.testing.assert_close(p, q, rtol=1e-6, atol=1e-8)
    assert MujocoDynamics.from_env("InvertedPendulum-v5").method == "step_fd"  # RK4
    with pytest.raises(ValueError, match="does not support the RK4 integrator"):
        MujocoDynamics.from_env("InvertedPendulum-v5", method="transition_fd")


@pytest.mark.parametrize("env_id", ["InvertedPendulum-v5", "Reacher-v5"])
def test_mujoco_step_matches_the_env(env_id):
    env = gym.make(env_id)
    env.reset(seed=0)
    base = env.unwrapped
    dyn = MujocoDynamics.from_env(env_id)
    rng = np.random.default_rng(0)
    x = torch.as_tensor(np.concatenate([base.data.qpos, base.data.qvel]), dtype=D)[None]
    for t in range(20):
        u = rng.uniform(-0.5, 0.5, size=dyn.action_dim)
        env.step(u)
        x = dyn.step(x, torch.as_tensor(u, dtype=D)[None], t)
        np.testing.assert_allclose(x[0].numpy(), np.concatenate([base.data.qpos, base.data.qvel]), atol=1e-8)
    if env_id == "Reacher-v5":  # the cost's forward kinematics is MuJoCo's
        # (the env's reward reads xpos as of the last substep's start; recompute it at the current state)
        mujoco.mj_kinematics(base.model, base.data)
        tip = ReacherCost.fingertip(x)[0].numpy()
        np.testing.assert_allclose(tip, base.get_body_com("fingertip")[:2], atol=1e-8)
        np.testing.assert_allclose(ReacherCost.target(x)[0].numpy(), base.get_body_com("target")[:2], atol=1e-8)


def test_mujoco_refuses_free_joints():
    model = mujoco.MjModel.from_xml_string(
        "<mujoco><worldbody><body><freejoint/><geom size='0.1'/></body></worldbody></mujoco>"
    )
    with pytest.raises(ValueError, match="nq=7, nv=6"):
        MujocoDynamics(model, 1)


def test_fitted_linear_gaussian_dynamics_recover_a_known_system():
    g = torch.Generator().manual_seed(0)
    C, N, T, n, m = 2, 200, 5, 3, 2
    A = torch.eye(n, dtype=D) + 0.2 * torch.randn(C, T, n, n, generator=g, dtype=D)
    B = torch.randn(C, T, n, m, generator=g, dtype=D)
    c = 0.1 * torch.randn(C, T, n, generator=g, dtype=D)
    X = [torch.randn(C, N, n, generator=g, dtype=D)]
    U = torch.randn(C, N, T, m, generator=g, dtype=D)
    for t in range(T):
        mean = (A[:, None, t] @ X[-1].unsqueeze(-1)).squeeze(-1) + (B[:, None, t] @ U[:, :, t].unsqueeze(-1)).squeeze(
            -1
        )
        X.append(mean + c[:, None, t] + 0.01 * torch.randn(C, N, n, generator=g, dtype=D))
    X = torch.stack(X, 2)
    lg = LinearGaussianDynamics.fit(X, U, regularization=1e-8)
    torch.testing.assert_close(lg.A, A, atol=5e-3, rtol=0)
    torch.testing.assert_close(lg.B, B, atol=5e-3, rtol=0)
    torch.testing.assert_close(lg.c, c, atol=5e-3, rtol=0)
    torch.testing.assert_close(
        torch.diagonal(lg.cov, dim1=-2, dim2=-1), torch.full((C, T, n), 1e-4, dtype=D), atol=5e-5, rtol=0
    )
    F_x, F_u = lg.linearize(X[:, 0], U[:, 0])
    assert F_x.shape == (C, T, n, n) and F_u.shape == (C, T, n, m)
    with pytest.raises(ValueError, match="non-finite entry"):
        LinearGaussianDynamics.fit(X.clone().index_fill_(1, torch.tensor([3]), float("nan")), U)
    with pytest.raises(ValueError, match="at least 2 rollouts"):
        LinearGaussianDynamics.fit(X[:, :1], U[:, :1])
