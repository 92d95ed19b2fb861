"""DAC on discrete actions: soft Q-learning on a replay priced by the discriminator (GAIL's or AIRL's), the action
read as its one-hot vector, AIRL's log π the live soft-Q policy's, and the learner keys of SAC refused."""

from __future__ import annotations

import pytest
import torch
from tensordict import TensorDict

from torchrl_irl.config.dac import DACDiscriminatorConfig
from torchrl_irl.config.offpolicy import SACConfig
from torchrl_irl.envs import NORM_KEY, make_env
from torchrl_irl.trainers.dac_builders import check_dac_inputs, make_dac_discriminator
from torchrl_irl.trainers.dac_data import ABSORBING_KEY, DAC_OBS_KEY, dac_transitions, make_agent_replay
from torchrl_irl.trainers.offpolicy import SoftQUpdate, make_soft_q_qvalue, make_soft_q_update, soft_q_actor

OBS, N_ACT, ALPHA, GAMMA = 4, 2, 0.05, 0.9


def _spec():
    return make_env("CartPole-v1").action_spec_unbatched  # OneHot(2), int64


def _ted(n: int, seed: int) -> TensorDict:
    """TED transitions with one-hot actions, two terminations, and an env reward poisoned with NaN."""
    g = torch.Generator().manual_seed(seed)
    terminated = torch.zeros(n, 1, dtype=torch.bool)
    terminated[[n // 3, n - 1]] = True
    action = torch.nn.functional.one_hot(torch.randint(N_ACT, (n,), generator=g), N_ACT)
    return TensorDict(
        {
            NORM_KEY: torch.randn(n, OBS, generator=g),
            "action": action,
            "next": {
                NORM_KEY: torch.randn(n, OBS, generator=g),
                "terminated": terminated,
                "truncated": torch.zeros(n, 1, dtype=torch.bool),
                "reward": torch.full((n, 1), float("nan")),  # the env's: never read
            },
        },
        [n],
    )


def _parts(kind: str):
    torch.manual_seed(0)
    spec = _spec()
    qvalue = make_soft_q_qvalue(spec, OBS, hidden_sizes=(16,))
    actor = soft_q_actor(qvalue, spec, alpha=ALPHA)
    rm = DACDiscriminatorConfig(kind=kind, hidden_sizes=[16], g_hidden_sizes=[16], h_hidden_sizes=[16], batch_size=8)
    expert = dac_transitions(_ted(24, 1), absorbing=True)
    disc = make_dac_discriminator(
        rm, gamma=GAMMA, obs_dim=OBS, action_dim=N_ACT, actor=actor, expert=expert, seed=0
    )  # the one-hot action read as its vector (reward_model_action_args of a OneHot spec)
    replay = make_agent_replay(100, 16, disc.reward)
    replay.extend(dac_transitions(_ted(40, 2), absorbing=True))
    update, _ = make_soft_q_update(qvalue, replay, gamma=GAMMA, tau=0.5, lr=1e-2, alpha=ALPHA)
    return qvalue, actor, disc, replay, update


@pytest.mark.parametrize("kind", ["gail", "airl"])
def test_discrete_update_targets_the_discriminator_reward(kind):
    """The soft-Q target is ``r_D + γ V̄(s')`` with ``r_D`` the live discriminator's reward of each sampled row (the
    NaN env reward never reaches it); shapes per row; a discriminator step changes the reward the next target uses."""
    qvalue, actor, disc, replay, update = _parts(kind)
    assert isinstance(update, SoftQUpdate)
    batch = replay.sample()  # priced on the way out
    rows = batch.shape[0]
    reward = batch.get(("next", "reward"))
    assert reward.shape == (rows, 1) and reward.isfinite().all()
    expected = disc.reward.compute_reward(batch.exclude(("next", "reward")))
    torch.testing.assert_close(reward.reshape(-1), expected.reshape(-1), rtol=0, atol=0)
    assert qvalue(batch.select(DAC_OBS_KEY).clone())["action_value"].shape == (rows, N_ACT)
    loss = update.loss
    with torch.no_grad(), loss.target_qvalue_network_params.to_module(loss.qvalue_network):
        q_next = loss.qvalue_network(batch.get("next").select(DAC_OBS_KEY).clone())["action_value"]
    v_next = ALPHA * torch.logsumexp(q_next / ALPHA, -1)
    v_next = torch.where(batch.get(("next", ABSORBING_KEY)).reshape(-1), q_next[:, 0], v_next)  # one action in s_a
    target = reward.reshape(-1) + GAMMA * v_next  # absorbing: terminated is cleared, every row bootstraps
    metrics = update.step(batch)
    torch.testing.assert_close(metrics["softq/target"], target.mean())
    torch.testing.assert_close(metrics["softq/reward_mean"], reward.mean())
    assert update.steps == 1 and metrics["softq/loss_qvalue"].isfinite()
    # the discriminator moves: the same rows are priced differently next time
    disc.update(replay.sample())
    again = disc.reward.compute_reward(batch.exclude(("next", "reward")))
    assert not torch.equal(again.reshape(-1), expected.reshape(-1))


def test_airl_log_pi_is_the_soft_q_policy_s():
    """AIRL's logit on discrete actions: ``f − log_softmax(Q(s, ·)/α)[a]`` of the live Q-network, 0 on absorbing
    rows; after a soft-Q step the log π follows the new Q."""
    qvalue, actor, disc, replay, update = _parts("airl")
    batch = replay.sample().exclude(("next", "reward"))
    rows = batch.shape[0]
    absorbing = batch.get(ABSORBING_KEY).reshape(-1)
    if not absorbing.any():  # make sure both kinds of rows are in the batch
        batch = torch.cat([batch, replay.storage[:][replay.storage[:].get(ABSORBING_KEY).reshape(-1)][:2]], 0)
        rows, absorbing = batch.shape[0], batch.get(ABSORBING_KEY).reshape(-1)
    assert absorbing.any() and (~absorbing).any()

    def expected_log_pi() -> torch.Tensor:
        with torch.no_grad():
            obs = torch.cat([batch.get(NORM_KEY), torch.zeros(rows, 1)], -1)  # the policy acts in real states
            q = qvalue.module(obs)
        log_pi = torch.log_softmax(q / ALPHA, -1).gather(-1, batch.get("action").argmax(-1, keepdim=True))
        return log_pi.reshape(-1).masked_fill(absorbing, 0.0)

    for _ in range(2):
        logits, extra = disc.loss._logits(batch, 0)
        with torch.no_grad():
            f = disc.network(batch.clone())["reward_f"].reshape(-1)
        torch.testing.assert_close(logits.detach(), f - expected_log_pi())
        torch.testing.assert_close(logits.detach()[absorbing], f[absorbing], rtol=0, atol=0)
        torch.testing.assert_close(extra["agent_log_prob"], expected_log_pi().mean())
        update()  # the Q-network moves; log π follows it


def test_sac_only_keys_are_refused_on_discrete_actions():
    spec = _spec()
    check_dac_inputs("CartPole-v1", spec, meta=None, stop_at_score=None, learner=SACConfig())
    for key, value in (("alpha_init", 0.5), ("activation", "tanh"), ("sac_fast_path", False)):
        with pytest.raises(ValueError, match=rf"{key}={value}: CartPole-v1 has OneHot \(discrete\) actions.*soft_q"):
            check_dac_inputs("CartPole-v1", spec, meta=None, stop_at_score=None, learner=SACConfig(**{key: value}))
    continuous = make_env("Pendulum-v1").action_spec_unbatched
    check_dac_inputs("Pendulum-v1", continuous, meta=None, stop_at_score=None, learner=SACConfig(alpha_init=0.5))
    with pytest.raises(ValueError, match=r"soft_q_alpha=0.1: Pendulum-v1 has continuous actions.*SAC"):
        check_dac_inputs("Pendulum-v1", continuous, meta=None, stop_at_score=None, learner=SACConfig(soft_q_alpha=0.1))
