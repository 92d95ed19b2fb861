"""DAgger against BC on the same initial demos, on a task where BC's errors compound.

The task: the point mass of :mod:`torchrl_irl.conditional` told to reach goal A, B or C, learnt by the branched
policy from one expert episode per command (3 demos, ~75 transitions). BC on those demos leaves the demonstrated
paths after a few steps and never comes back; DAgger labels the learner's own states and reaches the goals from
almost anywhere after three rounds of 600 labelled steps.

Stated margin (seed 0, 200 fresh episodes per policy): DAgger's selected policy succeeds >= 0.85, and at least
0.4 more often than the round-0 policy (BC on the same demos). Measured with this test's settings, seeds
0 / 1 / 2: BC 0.235 / 0.215 / 0.255, DAgger 1.0 / 1.0 / 0.855.
"""

from __future__ import annotations

from functools import partial

import pytest
import torch

from torchrl_irl.conditional import (
    PointMassNavEnv,
    collect_command_demos,
    make_conditional_actor,
    make_scripted_expert,
)
from torchrl_irl.dagger import AggregatedDataset, ExpertFirstSchedule, ExpertRelabel, MixturePolicy
from torchrl_irl.dagger.rollouts import rollout_episodes
from torchrl_irl.data import available_experts, episode_returns
from torchrl_irl.objectives import BehaviorCloningLoss
from torchrl_irl.trainers.base import TrainerHooks
from torchrl_irl.trainers.dagger import (
    BCFit,
    DAggerTrainer,
    PolicyArchive,
    RoundRollouts,
    agreement_rate,
    validate_policy,
)

NUM_ROUNDS, FRAMES_PER_ROUND, NUM_ENVS = 3, 600, 12


@pytest.fixture(autouse=True)
def _one_thread():
    # Small nets on a busy 2-core machine: one intra-op thread is ~10x faster than two.
    n = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(n)


def _success(policy, seed: int, episodes: int = 200) -> float:
    env = PointMassNavEnv((episodes,))
    return float(episode_returns(rollout_episodes(policy, env, episodes, max_steps=env.horizon, seed=seed)).mean())


def test_dagger_beats_bc_from_the_same_demos():
    torch.manual_seed(0)
    expert = make_scripted_expert()
    probe = PointMassNavEnv()
    demos = collect_command_demos(expert, 3, seed=0)  # one episode per command

    def learner():
        return make_conditional_actor("branched", probe.action_spec, 4, 3, hidden_sizes=(64, 64), head_sizes=(32,))

    actor = learner()
    relabel = ExpertRelabel(expert)
    loss = BehaviorCloningLoss(actor)
    loss.set_keys(action=relabel.out_key)
    optim = torch.optim.Adam(loss.parameters(), lr=3e-3)
    dataset = AggregatedDataset(demos.shape[0] + NUM_ROUNDS * FRAMES_PER_ROUND, keys=["observation", "command"])
    dataset.add(demos, round_index=0, label_from="action")
    mixture = MixturePolicy(expert, actor, generator=torch.Generator().manual_seed(1))
    low, high = probe.action_spec.space.low, probe.action_spec.space.high
    validate = partial(
        validate_policy,
        env=PointMassNavEnv((100,)),
        relabel=ExpertRelabel(expert),
        num_episodes=100,
        max_steps=probe.horizon,
        seed=1000,
        discrete=False,
        action_low=low,
        action_high=high,
    )
    archive = PolicyArchive()
    fit = BCFit(loss, optim, dataset, batch_size=128, generator=torch.Generator().manual_seed(0))
    rollouts = RoundRollouts(relabel, frames_per_round=FRAMES_PER_ROUND, env=PointMassNavEnv((NUM_ENVS,)))
    trainer = DAggerTrainer(
        fit,
        dataset,
        mixture,
        rollouts,
        ExpertFirstSchedule(),
        num_rounds=NUM_ROUNDS,
        num_steps_initial=500,
        num_steps_per_round=300,
        archive=archive,
        validate=validate,
        agreement_fn=partial(agreement_rate, discrete=False, low=low, high=high),
        hooks=TrainerHooks(progress=False),
    )
    result = trainer.train()
    state = trainer.state
    assert result.unit == "rounds" and result.steps == NUM_ROUNDS + 1 and len(result.eval_curve) == NUM_ROUNDS + 1
    # Bookkeeping: every round's policy kept, one expert call per round, labels = demos + rounds' frames.
    assert sorted(archive.weights) == list(range(NUM_ROUNDS + 1))
    assert int(relabel.num_expert_calls) == NUM_ROUNDS
    assert state.labelled_steps == len(dataset) == demos.shape[0] + NUM_ROUNDS * FRAMES_PER_ROUND
    assert dataset.round_counts() == {0: demos.shape[0], **{i: FRAMES_PER_ROUND for i in range(1, NUM_ROUNDS + 1)}}
    assert [h["dagger/beta"] for h in state.history] == [1.0, 1.0, 0.0, 0.0]
    best_val = max(h["validation/return"] for h in state.history)
    assert state.history[state.best_round]["validation/return"] == best_val

    bc = _success(archive.load_into(0, learner()), seed=5000)
    dagger = _success(archive.load_into(state.best_round, learner()), seed=5000)
    assert dagger >= 0.85, (bc, dagger, state.history)
    assert dagger - bc >= 0.4, (bc, dagger, state.history)


@pytest.mark.slow
@pytest.mark.skipif("Pendulum-v1" not in available_experts(), reason="Pendulum-v1 expert not shipped")
def test_dagger_beats_bc_on_pendulum_from_one_demo(tmp_path):
    """Pendulum-v1 from 1 shipped demo, 4 rounds of 400 labelled steps (~3 min on 2 busy cores).

    Stated margin (seed 0, 10 final episodes never used for selection): DAgger >= 0.8 expert-normalised, and
    >= 0.3 above BC on the same demo (DAgger's round 0). Measured (benchmarks/dagger.py, seeds 0/1/2):
    BC 0.39 / 0.13 / 0.55, DAgger 0.95 / 0.95 / 0.76.
    """
    from tests.recipes.conftest import load_recipe

    summary = load_recipe("dagger").main(
        [
            "env=Pendulum-v1",
            "num_demos=1",
            "seed=0",
            "num_rounds=4",
            "frames_per_round=400",
            "num_steps_initial=1000",
            "num_steps_per_round=500",
            "eval_episodes=5",
            "final_eval_episodes=10",
            "num_threads=1",
            f"log_dir={tmp_path}",
        ]
    )
    assert summary["normalized_score"] >= 0.8, summary
    assert summary["normalized_score"] - summary["bc_normalized_score"] >= 0.3, summary
