"""The batched evaluator against TorchRL's own env path, episode by episode."""

from __future__ import annotations

import math

import pytest
import torch
from torchrl.envs import ExplorationType, set_exploration_type

from torchrl_irl.envs import NORM_KEY, ObsNormStats, episode_seed, make_env
from torchrl_irl.eval import BatchedEvaluator, evaluate, evaluate_batched
from torchrl_irl.networks import make_actor


def _setup(env_id: str, normalize: bool):
    torch.manual_seed(0)
    env = make_env(env_id, seed=0)
    obs_dim = env.observation_spec["observation"].shape[-1]
    obs_norm = None
    if normalize:
        obs = env.rollout(50, break_when_any_done=False)["observation"]
        obs_norm = ObsNormStats.from_observations(obs)
    actor = make_actor(env.action_spec, obs_dim, hidden_sizes=(16,), in_key=NORM_KEY if normalize else "observation")
    return actor, obs_norm


def _torchrl_episode(actor, env_id: str, obs_norm, reset_seed: int) -> tuple[float, int]:
    """One deterministic episode through make_env + env.rollout, started from gym's reset(seed=reset_seed)."""
    env = make_env(env_id, obs_norm=obs_norm)
    td = env.reset()
    obs, _ = env.base_env._env.reset(seed=reset_seed)
    td["observation"] = torch.as_tensor(obs, dtype=torch.float32)
    if obs_norm is not None:
        td[NORM_KEY] = (td["observation"] - obs_norm.loc) / obs_norm.scale
    with set_exploration_type(ExplorationType.DETERMINISTIC), torch.no_grad():
        out = env.rollout(1000, actor, auto_reset=False, tensordict=td, break_when_any_done=True)
    return float(out["next", "reward"].sum()), int(out.shape[0])


@pytest.mark.parametrize(
    "env_id, normalize",
    [("Pendulum-v1", True), ("Hopper-v5", False), ("CartPole-v1", True)],
)
def test_batched_returns_match_torchrl_rollouts(env_id, normalize):
    actor, obs_norm = _setup(env_id, normalize)
    res = evaluate_batched(actor, env_id, obs_norm=obs_norm, num_episodes=3, seed=7)
    for k in range(3):
        ret, length = _torchrl_episode(actor, env_id, obs_norm, episode_seed(7, k))
        assert res.lengths[k] == length
        assert res.returns[k] == pytest.approx(ret, rel=1e-4, abs=1e-3)
    assert res.mean_return == pytest.approx(sum(res.returns) / 3)


def test_batched_is_seeded_and_reusable():
    actor, obs_norm = _setup("Pendulum-v1", True)
    ev = BatchedEvaluator("Pendulum-v1", obs_norm=obs_norm)
    a = ev(actor, num_episodes=4, seed=3)
    b = ev(actor, num_episodes=2, seed=3)
    c = ev(actor, num_episodes=4, seed=4)
    # the same episodes; only float32 rounding may differ, since a batch of 4 and of 2 can take other matmul kernels
    assert a.returns[:2] == pytest.approx(b.returns, rel=1e-6)
    assert a.returns != pytest.approx(c.returns, rel=1e-3)
    ev.close()


def test_same_distribution_as_evaluate():
    """Different reset seeds, same policy: the two evaluators estimate the same mean return."""
    actor, obs_norm = _setup("Pendulum-v1", True)
    n = 10
    fast = evaluate_batched(actor, "Pendulum-v1", obs_norm=obs_norm, num_episodes=n, seed=0)
    slow = evaluate(actor, make_env("Pendulum-v1", obs_norm=obs_norm), num_episodes=n, seed=0)
    pooled = (fast.std_return**2 / n + slow.std_return**2 / n) ** 0.5
    assert abs(fast.mean_return - slow.mean_return) < 4 * pooled + 1e-6


def test_bad_arguments_raise():
    actor, obs_norm = _setup("Pendulum-v1", True)
    ev = BatchedEvaluator("Pendulum-v1", obs_norm=obs_norm)
    with pytest.raises(ValueError, match="num_episodes"):
        ev(actor, num_episodes=0)
    with pytest.raises(ValueError, match="policy"):
        ev(None, num_episodes=1)


def test_dm_control_falls_back_to_rollouts():
    env = make_env("dm_control/cheetah-run")
    actor = make_actor(env.action_spec, env.observation_spec["observation"].shape[-1], hidden_sizes=(8,))
    ev = BatchedEvaluator("dm_control/cheetah-run", max_steps=20)
    res = ev(actor, num_episodes=2, seed=0)
    assert res.lengths == [20, 20]
    assert all(math.isfinite(r) for r in res.returns)  # r == r would pass on inf
    ev.close()


def test_random_baseline_is_seeded_and_leaves_the_global_rng_alone():
    """evaluate(None, seed=s): the same seed gives the same random return, whatever the global RNG was."""
    env = make_env("Pendulum-v1")
    torch.manual_seed(1)
    a = evaluate(None, env, num_episodes=2, seed=5)
    after = torch.rand(3)
    torch.manual_seed(2)
    b = evaluate(None, env, num_episodes=2, seed=5)
    assert a.returns == b.returns
    torch.manual_seed(1)
    assert torch.equal(torch.rand(3), after)  # the caller's stream did not move
    assert evaluate(None, env, num_episodes=2, seed=6).returns != a.returns
