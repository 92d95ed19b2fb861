"""DAC's parts: absorbing transitions, bootstrapping by flag, the reward priced per sampled batch, absorbing rows priced."""

from __future__ import annotations

import copy
import warnings

import pytest
import torch
from tensordict import TensorDict
from torchrl.objectives import SACLoss, SoftUpdate

from torchrl_irl.collectors import GymVectorCollector
from torchrl_irl.envs import NORM_KEY, ObsNormStats, make_env
from torchrl_irl.modules import policy_log_prob
from torchrl_irl.networks import make_actor
from torchrl_irl.objectives.airl import AIRLDiscriminatorLoss
from torchrl_irl.objectives.gail import GAILDiscriminatorLoss
from torchrl_irl.rewards.networks import LOGITS_KEY, AIRLRewardNet, make_discriminator
from torchrl_irl.rewards.transform import LearnedReward
from torchrl_irl.trainers.base import TrainerHooks
from torchrl_irl.trainers.dac import DACTrainer, StopAtScore
from torchrl_irl.trainers.dac_data import (
    ABSORBING_KEY,
    DAC_OBS_KEY,
    dac_transitions,
    make_agent_replay,
    make_dac_qvalue,
    uniform_random_actor,
)
from torchrl_irl.trainers.updates import DiscriminatorUpdate
from torchrl_irl.trainers.updates_sac import SACUpdate


def _ted(terminated: list[bool], truncated: list[bool], obs_dim: int = 2) -> TensorDict:
    n = len(terminated)
    return TensorDict(
        {
            NORM_KEY: torch.arange(n * obs_dim, dtype=torch.float32).reshape(n, obs_dim) + 1,
            "action": torch.full((n, 1), 0.5),
            "next": {
                NORM_KEY: -torch.arange(n * obs_dim, dtype=torch.float32).reshape(n, obs_dim) - 1,
                "terminated": torch.tensor(terminated).unsqueeze(-1),
                "truncated": torch.tensor(truncated).unsqueeze(-1),
            },
        },
        [n],
    )


def test_terminated_goes_to_absorbing_truncated_keeps_its_next_state():
    td = _ted([False, True, False], [False, False, True])
    rows = dac_transitions(td, absorbing=True)
    assert rows.batch_size == (4,)  # one absorbing self-loop appended for the one termination
    assert rows[ABSORBING_KEY].squeeze(-1).tolist() == [False, False, False, True]
    assert rows["next", ABSORBING_KEY].squeeze(-1).tolist() == [False, True, False, True]
    absorbing_obs = torch.tensor([0.0, 0.0, 1.0])
    # the terminating transition: next state is s_a, no longer 'terminated' (it bootstraps into Q(s_a))
    assert torch.equal(rows["next", DAC_OBS_KEY][1], absorbing_obs)
    assert not rows["next", "terminated"].any() and not rows["next", "done"][1].item()
    # the self-loop: s_a -> s_a with a zero action, bootstrapping
    assert torch.equal(rows[DAC_OBS_KEY][3], absorbing_obs) and torch.equal(rows["action"][3], torch.zeros(1))
    # the truncated transition keeps its real next state and its flag; real states carry indicator 0
    assert rows["next", "truncated"].squeeze(-1).tolist() == [False, False, True, False]
    assert torch.equal(rows["next", DAC_OBS_KEY][2], torch.cat([td["next", NORM_KEY][2], torch.zeros(1)]))
    assert torch.equal(rows[DAC_OBS_KEY][:3, :2], td[NORM_KEY]) and not rows[DAC_OBS_KEY][:3, 2].any()
    assert ("next", "reward") not in rows.keys(True)  # nothing priced at storage time

    plain = dac_transitions(td, absorbing=False)
    assert plain.batch_size == (3,) and plain["next", "terminated"].squeeze(-1).tolist() == [False, True, False]
    assert not plain["next", ABSORBING_KEY].any()


def test_dac_transitions_names_missing_keys():
    with pytest.raises(KeyError, match="observation_norm"):
        dac_transitions(TensorDict({"action": torch.zeros(2, 1)}, [2]), absorbing=True)


def _sac(obs_dim: int = 2, seed: int = 0):
    torch.manual_seed(seed)
    spec = make_env("Pendulum-v1").action_spec_unbatched
    actor = make_actor(spec, obs_dim, hidden_sizes=(8,), in_key=NORM_KEY)
    qvalue = make_dac_qvalue(obs_dim, 1, hidden_sizes=(8,))
    loss = SACLoss(
        actor,
        qvalue,
        num_qvalue_nets=2,
        loss_function="l2",
        action_spec=spec,
        reduction="none",
        scalar_output_mode="exclude",
    )
    loss.make_value_estimator(gamma=0.9)
    return loss, actor


def test_truncated_and_absorbing_bootstrap_terminated_does_not():
    """Q ≡ 1 everywhere and α ≈ 0: the target is r + γ·1 where it bootstraps and r where it does not."""
    loss, _ = _sac()
    with torch.no_grad():
        for name, p in loss.named_parameters():
            if "qvalue" in name:
                p.zero_()
                if name.endswith("bias") and p.shape == (2, 1):  # the output layer's bias of both Q-nets
                    p.fill_(1.0)
        loss.log_alpha.fill_(-50.0)
    with warnings.catch_warnings():  # tau=1 (a hard copy) is legitimate here; TorchRL warns about it
        warnings.simplefilter("ignore")
        SoftUpdate(loss, tau=1.0).step()  # targets = the online nets
    td = _ted([False, True, False], [False, False, True])
    for absorbing, expected in ((True, [0.9, 0.9, 0.9, 0.9]), (False, [0.9, 0.0, 0.9])):
        rows = dac_transitions(td, absorbing=absorbing)
        rows.set(("next", "reward"), torch.zeros(rows.shape[0], 1))
        q_loss = loss(rows)["loss_qvalue"]  # Σ over the 2 Q-nets of (Q − y)², Q = 1
        torch.testing.assert_close(q_loss, 2 * (1 - torch.tensor(expected)) ** 2)


def _tiny_run(env_id: str, *, absorbing: bool, frames: int, seed: int = 0, airl: bool = False):
    """A tiny DACTrainer over the lean collector; returns the trainer, the discriminator and the SAC batches seen.

    ``airl``: AIRL's discriminator (as ``recipes/dac discriminator=airl``): the reward network prices the replay with
    ``f``, the loss recomputes ``log π`` with the live actor.
    """
    torch.manual_seed(seed)
    probe = make_env(env_id)
    spec = probe.action_spec_unbatched
    obs_dim = probe.observation_spec["observation"].shape[-1]
    obs_norm = ObsNormStats(loc=torch.zeros(obs_dim), scale=torch.ones(obs_dim))
    actor = make_actor(spec, obs_dim, hidden_sizes=(16,), in_key=NORM_KEY)
    qvalue = make_dac_qvalue(obs_dim, spec.shape[-1], hidden_sizes=(16,))
    expert_td = _ted([False] * 63 + [True], [False] * 64, obs_dim)
    expert_td["action"] = torch.zeros(64, spec.shape[-1])
    expert = dac_transitions(expert_td, absorbing=absorbing)
    if airl:
        disc = AIRLRewardNet(
            obs_dim + 1,
            spec.shape[-1],
            discount=0.99,
            g_hidden_sizes=(16,),
            h_hidden_sizes=(16,),
            observation_key=DAC_OBS_KEY,
        )
        reward = LearnedReward(disc, form="f")
        disc_loss = AIRLDiscriminatorLoss(
            disc, actor, no_policy_key=ABSORBING_KEY, expert_batch_size=32, gradient_penalty_coeff=10.0
        )
    else:
        disc = make_discriminator(obs_dim + 1, spec.shape[-1], hidden_sizes=(16,), observation_key=DAC_OBS_KEY)
        reward = LearnedReward(disc, form="f", in_key=LOGITS_KEY)
        disc_loss = GAILDiscriminatorLoss(
            disc, expert_batch_size=32, agent_batch_size=None, gradient_penalty_coeff=10.0
        )
    replay = make_agent_replay(10_000, 32, reward)
    disc_update = DiscriminatorUpdate(
        disc_loss, torch.optim.Adam(disc_loss.parameters(), lr=1e-2), expert=expert, num_updates=1
    )
    loss = SACLoss(
        actor,
        qvalue,
        num_qvalue_nets=2,
        loss_function="l2",
        action_spec=spec,
        reduction="none",
        scalar_output_mode="exclude",
    )
    loss.make_value_estimator(gamma=0.99)
    sac = SACUpdate(loss, torch.optim.Adam(loss.parameters(), lr=1e-3), SoftUpdate(loss, tau=0.05), replay)
    collector = GymVectorCollector(
        env_id, actor, num_envs=1, frames_per_batch=20, total_frames=frames, obs_norm=obs_norm, seed=seed
    )
    trainer = DACTrainer(
        collector,
        replay=replay,
        discriminator_update=disc_update,
        sac_update=sac,
        actor=actor,
        warmup_actor=uniform_random_actor(spec),
        init_random_frames=20,
        utd_ratio=0.5,
        discriminator_every=1,
        discriminator_batch_size=32,
        absorbing=absorbing,
        hooks=TrainerHooks(progress=False),
    )
    seen: list[dict] = []
    snapshot = copy.deepcopy(disc)  # the discriminator as it was when the first rows were collected
    out_key = "reward_f" if airl else LOGITS_KEY

    def record(module, args):
        batch = args[0]
        with torch.no_grad():  # the discriminator *now*, i.e. after this round's discriminator step
            now = disc(batch.select(*disc.in_keys).copy())[out_key]
            then = snapshot(batch.select(*disc.in_keys).copy())[out_key]
            log_pi, _ = policy_log_prob(actor, batch)
        seen.append(
            {
                "batch": batch.clone(),
                "now": now,
                "then": then,
                "log_pi": log_pi,
                "disc_steps": trainer.state.discriminator_steps,
            }
        )

    loss.register_forward_pre_hook(record)
    trainer.actor_network = actor  # for the tests of AIRL's log π
    trainer.disc_loss = disc_loss
    return trainer, seen


def test_sac_reward_is_the_current_discriminator_on_the_sampled_batch():
    trainer, seen = _tiny_run("Pendulum-v1", absorbing=True, frames=80)
    trainer.train()
    assert trainer.state.sac_steps == 30 and len(seen) == 30  # (80 − 20) · 0.5
    for rec in seen:
        assert rec["disc_steps"] >= 1
        torch.testing.assert_close(rec["batch"]["next", "reward"], rec["now"], rtol=0, atol=0)
    # the discriminator moved (lr 1e-2): the price is not the one a stored reward would have kept
    assert not torch.allclose(seen[-1]["batch"]["next", "reward"], seen[-1]["then"])


def test_absorbing_transitions_are_stored_sampled_and_priced():
    """InvertedPendulum under random actions falls within a few dozen steps: every fall adds an absorbing row."""
    trainer, seen = _tiny_run("InvertedPendulum-v5", absorbing=True, frames=200, seed=1)
    trainer.train()
    st = trainer.state
    assert st.saw_termination and st.absorbing_entries >= 3
    stored = trainer.replay.storage[: len(trainer.replay)]  # the stored rows, without the sample-time pricing
    assert int(stored[ABSORBING_KEY].sum()) == st.absorbing_entries == int(stored["next", ABSORBING_KEY].sum()) // 2
    rows = [r for r in seen if r["batch"][ABSORBING_KEY].any()]
    assert rows, "no SAC batch sampled an absorbing row"
    for rec in rows:
        mask = rec["batch"][ABSORBING_KEY].squeeze(-1)
        reward = rec["batch"]["next", "reward"][mask]
        torch.testing.assert_close(reward, rec["now"][mask], rtol=0, atol=0)
        assert torch.allclose(reward, reward[0].expand_as(reward))  # one state, one action (0): one price
        obs = rec["batch"][DAC_OBS_KEY][mask]
        assert torch.equal(obs[:, -1], torch.ones(len(obs))) and not obs[:, :-1].any()


def test_terminations_without_absorbing_state_raise():
    trainer, _ = _tiny_run("InvertedPendulum-v5", absorbing=False, frames=200, seed=1)
    with pytest.raises(ValueError, match="variable horizon"):
        trainer.train()


def test_airl_log_prob_is_the_live_policy_on_each_sampled_batch():
    """discriminator=airl: each discriminator step's log π(a|s) is the actor's *at that step*, on that replay sample
    and on the expert rows; 0 on absorbing rows; nothing is stored at collection (the replay holds no log π)."""
    trainer, _ = _tiny_run("InvertedPendulum-v5", absorbing=True, frames=200, seed=1, airl=True)
    actor, loss = trainer.actor_network, trainer.disc_loss
    first_actor = copy.deepcopy(actor)
    steps: list[dict] = []

    def before(module, args):
        td = args[0]
        with torch.no_grad():
            for side in ("expert", "agent"):
                rows = td[side]
                live, _ = policy_log_prob(actor, rows)
                old, _ = policy_log_prob(first_actor, rows)
                no_policy = rows[ABSORBING_KEY].reshape(live.shape)
                steps.append({"side": side, "live": live.masked_fill(no_policy, 0), "old": old, "abs": no_policy})

    captured: list[torch.Tensor] = []
    original = loss._logits

    def logits(inputs, n_expert):  # the logit the loss trains on, f − log π, and f itself
        out, extra = original(inputs, n_expert)
        f = loss._read(loss._run(inputs), "reward_f", "reward").reshape(-1)
        captured.append((f - out).detach())  # = the log π the loss used, per row (expert rows first)
        return out, extra

    loss.register_forward_pre_hook(before)
    loss._logits = logits
    trainer.train()
    stored = trainer.replay.storage[: len(trainer.replay)]
    assert not any("log_prob" in str(k) for k in stored.keys(True, True))
    assert trainer.state.discriminator_steps == len(captured) >= 10
    moved = False
    for i, used in enumerate(captured):
        expert, agent = steps[2 * i], steps[2 * i + 1]
        n_e = used.shape[0] - agent["live"].shape[0]  # the loss samples expert_batch_size expert rows
        torch.testing.assert_close(used[n_e:], agent["live"], rtol=0, atol=1e-6)  # the whole replay sample
        # the sampled expert rows: each used log π is the live actor's on one of them (0 on absorbing rows)
        diff = (used[:n_e, None] - expert["live"][None, :]).abs().min(-1).values
        assert diff.max() <= 1e-6
        assert not used[n_e:][agent["abs"]].any()  # absorbing rows: log π = 0
        moved |= not torch.allclose(agent["live"][~agent["abs"]], agent["old"][~agent["abs"]])
    assert moved, "the actor never moved: the test could not tell live log π from a stored one"
    assert any(s["abs"].any() for s in steps[1::2]), "no absorbing row reached the discriminator"


def test_airl_sac_reward_is_f_of_the_current_discriminator():
    """The SAC reward under discriminator=airl is f (not f − log π: SAC adds its own −α log π), from the reward
    network as it is when the batch is drawn; absorbing rows are priced with AIRL's shaping through h(s_a)."""
    trainer, seen = _tiny_run("InvertedPendulum-v5", absorbing=True, frames=200, seed=1, airl=True)
    trainer.train()
    assert len(seen) == trainer.state.sac_steps == 90
    for rec in seen:
        reward = rec["batch"]["next", "reward"]
        torch.testing.assert_close(reward, rec["now"], rtol=0, atol=0)
        real = ~rec["batch"][ABSORBING_KEY].squeeze(-1)
        assert not torch.allclose(reward[real], rec["now"][real] - rec["log_pi"].reshape(-1, 1)[real])
    assert not torch.allclose(seen[-1]["batch"]["next", "reward"], seen[-1]["then"])
    assert any(r["batch"][ABSORBING_KEY].any() for r in seen)


def test_airl_shaping_into_and_in_the_absorbing_state():
    """f = g + γ·h(s') − h(s) with s_a a state like any other: into s_a, g(s,a) + γ·h(s_a) − h(s) (the
    termination does not zero h(s_a)); the self-loop, g(s_a, 0) − (1 − γ)·h(s_a)."""
    torch.manual_seed(0)
    net = AIRLRewardNet(2 + 1, 1, discount=0.9, g_hidden_sizes=(8,), h_hidden_sizes=(8,), observation_key=DAC_OBS_KEY)
    rows = dac_transitions(_ted([False, True, False], [False, False, True]), absorbing=True)
    with torch.no_grad():
        out = net(rows.clone())
    f, g, pot, next_pot = out["reward_f"], out["reward_g"], out["potential"], out["next", "potential"]
    torch.testing.assert_close(f, g + 0.9 * next_pot - pot)
    h_abs = next_pot[1]  # the next state of the terminating transition is s_a ...
    torch.testing.assert_close(pot[3], h_abs)  # ... the same state as the self-loop's, one potential
    torch.testing.assert_close(f[1], g[1] + 0.9 * h_abs - pot[1])
    torch.testing.assert_close(f[3], g[3] - 0.1 * h_abs)


def test_stop_at_score_ends_the_run_after_patience_evaluations_in_a_row():
    """Scores 0.5, 0.95, 0.8, 0.92, 0.93: one eval >= 0.9 is not enough, the 4th and 5th in a row end the run."""
    trainer, _ = _tiny_run("Pendulum-v1", absorbing=True, frames=400)
    scores = iter([0.5, 0.95, 0.8, 0.92, 0.93, 0.99, 0.99])
    trainer.hooks.evaluate = lambda: {"eval/return": 0.0, "eval/normalized_score": next(scores)}
    trainer.hooks.eval_interval = 20  # = frames_per_batch: one evaluation per batch
    trainer.hooks.callbacks = [StopAtScore(0.9, patience=2)]
    result = trainer.train()
    assert [row[2] for row in result.eval_curve] == [0.5, 0.95, 0.8, 0.92, 0.93]
    assert [row[0] for row in result.eval_curve] == [20, 40, 60, 80, 100]
    assert all(type(row[0]) is int for row in result.eval_curve)
    assert result.steps == 100 and result.stopped_early == "stop_at_score"
    assert trainer.train().steps == 100  # the curve already reached the target: stopped before collecting
    trainer.hooks.callbacks = []  # without a target the same trainer runs its whole budget
    trainer.hooks.evaluate = lambda: {"eval/return": 0.0, "eval/normalized_score": 1.0}
    result = trainer.train()
    assert result.steps == 400 and result.stopped_early is None


def test_stop_at_score_needs_an_evaluation():
    trainer, _ = _tiny_run("Pendulum-v1", absorbing=True, frames=40)
    kwargs = {k: getattr(trainer, k) for k in ("replay", "discriminator_update", "sac_update")}
    with pytest.raises(ValueError, match="stop_at_score=0.9 needs an evaluation"):
        DACTrainer(
            trainer.collector,
            **kwargs,
            actor=trainer.actor_network,
            warmup_actor=trainer.actor_network,
            init_random_frames=0,
            utd_ratio=1.0,
            discriminator_every=1,
            discriminator_batch_size=8,
            absorbing=True,
            hooks=TrainerHooks(callbacks=[StopAtScore(0.9)]),
        )
