"""The adversarial loop's parts: lean collector semantics and resume, PPO fast path == ClipPPOLoss, horizon guard."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
import torch
from tensordict import TensorDict
from torchrl.objectives import ClipPPOLoss
from torchrl.objectives.value import GAE

from torchrl_irl.collectors import GymVectorCollector
from torchrl_irl.envs import NORM_KEY, ObsNormStats, episode_seed, make_env
from torchrl_irl.modules import TensorActor
from torchrl_irl.networks import make_actor, make_value
from torchrl_irl.trainers.adversarial import check_fixed_horizon
from torchrl_irl.trainers.updates import DiscriminatorUpdate, PPOUpdate

OBS_NORM = ObsNormStats(loc=torch.tensor([0.1, -0.2, 0.3]), scale=torch.tensor([0.7, 0.8, 2.0]))


def _actor(seed: int = 0):
    torch.manual_seed(seed)
    spec = make_env("Pendulum-v1").action_spec_unbatched
    return make_actor(spec, 3, hidden_sizes=(16,), activation="tanh", in_key=NORM_KEY, state_dependent_scale=False)


def _collector(actor, **kw):
    args = {"num_envs": 2, "frames_per_batch": 300, "total_frames": -1, "obs_norm": OBS_NORM, "seed": 3}
    args.update(kw)
    return GymVectorCollector("Pendulum-v1", actor, **args)


def test_tensor_actor_matches_probabilistic_actor():
    actor = _actor()
    td = TensorDict({NORM_KEY: torch.randn(7, 3)}, [7])
    ref = actor.get_dist(td)
    dist = TensorActor(actor).dist(td[NORM_KEY])
    assert type(dist) is type(ref)
    action = ref.sample()
    torch.testing.assert_close(dist.log_prob(action), ref.log_prob(action), rtol=0, atol=0)


def test_lean_collector_is_ted_with_truncation_and_matches_gym():
    """Keys and flags as TorchRL's Collector + make_env emit; observations, rewards equal a plain gym replay."""
    torch.manual_seed(0)
    collector = _collector(_actor())
    batch = collector.next_batch()
    assert batch.batch_size == (2, 150)
    for key in (
        "observation",
        NORM_KEY,
        "action",
        "action_log_prob",
        ("next", "observation"),
        ("next", NORM_KEY),
        ("next", "reward"),
        ("next", "done"),
        ("next", "terminated"),
        ("next", "truncated"),
        ("next", "episode_reward"),
        ("next", "step_count"),
    ):
        assert key in batch.keys(True), key
    batch2 = collector.next_batch()
    both = torch.cat([batch, batch2], 1)  # [2, 300]: one Pendulum episode ends (truncated) at step 200
    trunc = both["next", "truncated"].squeeze(-1)
    assert trunc[:, 199].all() and trunc.sum() == 2 and not both["next", "terminated"].any()
    assert torch.equal(both["next", "done"], both["next", "truncated"])
    assert both["next", "step_count"][:, 199].eq(200).all() and both["next", "step_count"][:, 200].eq(1).all()
    torch.testing.assert_close(both[NORM_KEY], (both["observation"] - OBS_NORM.loc) / OBS_NORM.scale)
    # Env 0, episodes 0 and 2 of the run (envs reset in order: 0, 1 at start, then 0 again at step 200).
    env = gym.make("Pendulum-v1")
    obs, _ = env.reset(seed=episode_seed(3, 0))
    total = 0.0
    for t in range(200):
        assert np.array_equal(both["observation"][0, t].numpy(), np.asarray(obs, dtype=np.float32)), t
        obs, r, _, _, _ = env.step(both["action"][0, t].numpy())
        total += r
        assert both["next", "reward"][0, t, 0].item() == pytest.approx(r, abs=1e-5)
        assert np.array_equal(both["next", "observation"][0, t].numpy(), np.asarray(obs, dtype=np.float32))
    assert both["next", "episode_reward"][0, 199, 0].item() == pytest.approx(total, rel=1e-5)
    obs, _ = env.reset(seed=episode_seed(3, 2))
    assert np.array_equal(both["observation"][0, 200].numpy(), np.asarray(obs, dtype=np.float32))


def test_lean_collector_state_dict_resumes_episodes_bitwise():
    actor = _actor()
    a = _collector(actor)
    a.next_batch()
    state = a.state_dict()
    rng = torch.get_rng_state()
    expected = a.next_batch()
    b = _collector(actor, seed=99)  # other seed: everything must come from the state
    b.load_state_dict(state)
    torch.set_rng_state(rng)
    got = b.next_batch()
    assert (got == expected).all()
    assert b.frames == a.frames == 600


def test_lean_collector_refuses_a_replay_that_does_not_match():
    actor = _actor()
    a = _collector(actor)
    a.next_batch()
    state = a.state_dict()
    state["observation"] = state["observation"] + 1.0
    with pytest.raises(RuntimeError, match="did not reproduce"):
        _collector(actor).load_state_dict(state)


def _ppo_batch(actor, critic):
    torch.manual_seed(1)
    batch = _collector(actor, frames_per_batch=256).next_batch()
    batch["next", "reward"] = torch.randn_like(batch["next", "reward"])
    with torch.no_grad():
        GAE(gamma=0.99, lmbda=0.95, value_network=critic, average_gae=False)(batch)
    return batch


@pytest.mark.parametrize("normalize_advantage", [True, False])
def test_ppo_fast_path_equals_clip_ppo_loss(normalize_advantage):
    """Same minibatches, same ClipPPOLoss objective: the tensor path ends at the same parameters."""
    results = []
    for fast in (False, True):
        actor = _actor(seed=5)
        torch.manual_seed(6)
        critic = make_value(3, hidden_sizes=(16,), in_key=NORM_KEY)
        batch = _ppo_batch(actor, critic)
        loss = ClipPPOLoss(
            actor,
            critic,
            clip_epsilon=0.2,
            entropy_bonus=False,
            critic_coeff=0.5,
            loss_critic_type="l2",
            normalize_advantage=normalize_advantage,
        )
        update = PPOUpdate(
            loss,
            torch.optim.Adam(loss.parameters(), lr=3e-3),
            num_epochs=3,
            minibatch_size=50,
            max_grad_norm=0.5,
            generator=torch.Generator().manual_seed(0),
            fast=fast,
        )
        assert update.fast is fast
        metrics = update(batch)
        results.append(([p.detach().clone() for p in loss.parameters()], metrics))
    (p_slow, m_slow), (p_fast, m_fast) = results
    for a, b in zip(p_slow, p_fast, strict=True):
        torch.testing.assert_close(a, b, rtol=1e-5, atol=1e-6)
    for key in ("policy/loss_objective", "policy/loss_critic", "policy/kl", "policy/clip_fraction"):
        assert m_fast[key] == pytest.approx(m_slow[key], rel=1e-4, abs=1e-6), key


def test_ppo_fast_path_declines_configurations_it_does_not_cover():
    actor = _actor()
    critic = make_value(3, hidden_sizes=(16,), in_key=NORM_KEY)
    loss = ClipPPOLoss(actor, critic, entropy_bonus=True, entropy_coeff=0.01)
    update = PPOUpdate(loss, torch.optim.Adam(loss.parameters()), num_epochs=1, minibatch_size=8, fast=True)
    assert not update.fast and "entropy" in update.fast_reason


def test_variable_horizon_is_refused_unless_allowed():
    terminated = torch.zeros(4, 1, dtype=torch.bool)
    assert check_fixed_horizon(terminated, where="x", allow_variable_horizon=False) is False
    terminated[2] = True
    with pytest.raises(ValueError, match="survival incentive.*allow_variable_horizon=true"):
        check_fixed_horizon(terminated, where="agent batch 1", allow_variable_horizon=False)
    assert check_fixed_horizon(terminated, where="x", allow_variable_horizon=True) is True


def test_discriminator_update_drops_the_expert_env_reward(demos):
    update = DiscriminatorUpdate(torch.nn.Linear(1, 1), None, expert=demos, num_updates=0)
    assert ("next", "reward") in demos.keys(True)
    assert ("next", "reward") not in update.expert.keys(True)
    assert ("next", "observation") in update.expert.keys(True)


@pytest.mark.parametrize("bounds", [(-2.0, 2.0), (-1.0, 1.0)])
def test_tensor_actor_fast_sample_and_log_prob_are_tanh_normal(bounds):
    from torchrl.data import Bounded

    torch.manual_seed(0)
    spec = Bounded(*bounds, shape=(2,))
    actor = make_actor(spec, 3, hidden_sizes=(16,), activation="tanh", state_dependent_scale=False)
    fast = TensorActor(actor)
    assert fast.tanh_normal
    obs = torch.randn(64, 3)
    state = torch.get_rng_state()
    action, params = fast.sample(obs)
    torch.set_rng_state(state)
    with torch.no_grad():
        expected = fast.dist(obs).sample()
    assert torch.equal(action, expected)  # bitwise: the same calls as TanhNormal.sample
    action[0] = torch.tensor(bounds)  # actions on the bounds stay finite, as in TanhNormal
    ref = fast.dist(obs).log_prob(action)
    idx = torch.tensor([5, 0, 17])
    got = fast.log_prob_fn(action)(obs[idx], idx)
    torch.testing.assert_close(got, ref[idx], rtol=1e-5, atol=1e-4)


def test_ppo_gradient_clip_is_torch_clip_grad_norm():
    actor = _actor()
    critic = make_value(3, hidden_sizes=(16,), in_key=NORM_KEY)
    loss = ClipPPOLoss(actor, critic, entropy_bonus=False)
    update = PPOUpdate(loss, torch.optim.Adam(loss.parameters()), num_epochs=1, minibatch_size=8, max_grad_norm=0.1)
    for p in update.params:
        p.grad = torch.randn_like(p)
    grads = [p.grad.clone() for p in update.params]
    norm = update._clip_grad_norm()
    ours = [p.grad.clone() for p in update.params]
    for p, g in zip(update.params, grads, strict=True):
        p.grad = g
    ref = torch.nn.utils.clip_grad_norm_(update.params, 0.1)
    assert torch.equal(norm, ref)
    assert all(torch.equal(a, p.grad) for a, p in zip(ours, update.params, strict=True))


def test_non_finite_guard_skips_then_raises():
    from torchrl_irl.trainers.updates import NonFiniteGuard

    guard = NonFiniteGuard("x", max_consecutive=2)
    assert guard.ok(torch.tensor(1.0))
    assert not guard.ok(torch.tensor(float("nan")))
    assert guard.ok(torch.tensor(0.5)) and guard.skipped == 1 and guard.consecutive == 0
    assert not guard.ok(torch.tensor(float("inf")))
    with pytest.raises(FloatingPointError, match="2 non-finite losses in a row"):
        guard.ok(torch.tensor(float("nan")))
