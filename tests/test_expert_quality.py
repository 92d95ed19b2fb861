"""The judgement of an expert (torchrl_irl.expert_quality): the flattening rule, the references, the caveats the
loaders and the scores give, and the curve the expert trainer keeps across a resume from an older checkpoint."""

from __future__ import annotations

import json
import logging
import math

import pytest
import torch
from tensordict import TensorDict
from torch.utils.tensorboard import SummaryWriter

from torchrl_irl.expert_quality import (
    FAR_BELOW,
    REFERENCE_RETURNS,
    curve_flattened,
    expert_caveat,
    judge_expert,
)


def _curve(returns, every=10_000):
    return [[every * (i + 1), r] for i, r in enumerate(returns)]


@pytest.mark.parametrize(
    ("returns", "flattened"),
    [
        ([100, 2000, 2900, 2950, 3000, 2980], True),  # at the best for the last three
        ([100, 1000, 2000, 3000], False),  # still climbing
        ([100, 2000, 3000, 2990, 3000, 3150], False),  # a new best by 5% of the span: still improving
        ([100, 3000, 3000, 1500, 3000], False),  # a fall in the last three
        ([-1200, -400, -170, -165, -160, -162], True),  # negative returns: the rule works from the random return
    ],
)
def test_the_flattening_rule(returns, flattened):
    judged = curve_flattened(_curve(returns), random_return=-1200.0 if returns[0] < 0 else 0.0)
    assert judged["flattened"] is flattened, judged["reason"]
    assert "last 3 evaluations" in judged["rule"]


def test_too_short_or_missing_curves_are_unknown_and_bad_settings_refused():
    assert curve_flattened(None, 0.0)["flattened"] is None
    short = curve_flattened(_curve([1, 2, 3]), 0.0)
    assert short["flattened"] is None and "needs at least 4" in short["reason"]
    assert curve_flattened(_curve([float("nan"), 1, 1, 1, 1]), 0.0)["evaluations"] == 4
    assert curve_flattened(_curve([-5, -5, -5, -5]), 0.0)["flattened"] is False  # never above random
    with pytest.raises(ValueError, match="window=0"):
        curve_flattened(_curve([1, 2, 3, 4]), 0.0, window=0)


def test_references_carry_their_source_and_the_fraction_is_from_random():
    for env, ref in REFERENCE_RETURNS.items():
        assert ref.source and ref.measured_on and math.isfinite(ref.return_mean), env
    judged = judge_expert("HalfCheetah-v5", 4143.2, -296.3, None)
    ref = judged["reference"]
    assert ref["return_mean"] == pytest.approx(9535.451) and "rl-baselines3-zoo" in ref["source"]
    assert ref["fraction"] == pytest.approx((4143.2 + 296.3) / (9535.451 + 296.3))
    assert ref["fraction"] < FAR_BELOW and ref["far_below"]
    assert any("0.45 of the published SAC reference" in w for w in judged["judgement_warnings"])
    assert judge_expert("Reacher-v5", -4.0, -43.0, None)["reference"] is None  # no published number kept


def test_caveats_for_scores(tmp_path):
    flat = {"env_id": "Hopper-v5", "expert_return_mean": 3000.0, "random_return_mean": 20.0}
    flat.update(judge_expert("Hopper-v5", 3000.0, 20.0, _curve([100, 2900, 3000, 2990, 2995])))
    assert flat["convergence"]["flattened"] and expert_caveat(flat) is None
    rising = {"env_id": "Hopper-v5", "expert_return_mean": 3000.0, "random_return_mean": 20.0}
    rising.update(judge_expert("Hopper-v5", 3000.0, 20.0, _curve([100, 1000, 2000, 3000])))
    assert "whose evaluation curve had not flattened" in expert_caveat(rising)
    assert "whose its" not in expert_caveat(rising)
    old = {"env_id": "Pendulum-v1", "expert_return_mean": -167.0, "random_return_mean": -1205.0}  # no judgement
    assert "convergence is unknown (its metadata records no evaluation curve)" in expert_caveat(old)
    assert expert_caveat(None) is None


def test_the_loader_says_when_it_scores_against_an_expert_that_had_not_converged(tmp_path, caplog):
    from torchrl_irl.data import load_metadata

    folder = tmp_path / "Pendulum-v1"
    folder.mkdir()
    meta = {"env_id": "Pendulum-v1", "expert_return_mean": -300.0, "random_return_mean": -1200.0}
    meta.update(judge_expert("Pendulum-v1", -300.0, -1200.0, _curve([-1200, -900, -600, -300])))
    (folder / "metadata.json").write_text(json.dumps(meta))
    with caplog.at_level(logging.INFO, logger="torchrl_irl.expert_quality"):
        load_metadata("Pendulum-v1", tmp_path, scoring=True)
    assert any(r.levelno == logging.WARNING and "had not flattened" in r.getMessage() for r in caplog.records)


def test_shipped_experts_are_judged_from_what_their_metadata_records():
    from torchrl_irl.data import available_experts, load_metadata
    from torchrl_irl.data.experts import shipped_assets_dir

    for env in available_experts(shipped_assets_dir()):
        meta = load_metadata(env, shipped_assets_dir())
        assert "convergence" in meta and "reference" in meta, f"{env}: metadata carries no judgement"
        recorded = meta.get("eval_curve")
        expected = judge_expert(env, meta["expert_return_mean"], meta["random_return_mean"], recorded)
        assert meta["convergence"] == expected["convergence"], env
        assert meta["reference"] == expected["reference"], env
        assert meta["judgement_warnings"] == expected["judgement_warnings"], env


def test_the_expert_trainer_keeps_its_curve_and_fills_an_older_checkpoints_part_from_its_events(tmp_path):
    from torchrl_irl.trainers.base import TrainerHooks
    from torchrl_irl.trainers.expert import _FramesTrainer as FramesTrainer
    from torchrl_irl.trainers.expert import expert_eval_curve, new_progress

    class Batches:  # two batches of 50 frames, no env needed
        def __init__(self, total_frames):
            self.batches = [
                TensorDict({"next": {"done": torch.zeros(50, 1, dtype=torch.bool)}}, [50])
                for _ in range(total_frames // 50)
            ]

        def __iter__(self):
            return iter(self.batches)

        def shutdown(self):
            pass

    class Trainer(FramesTrainer):
        def update(self, batch, collector):
            return {}

    returns = iter([-500.0, -300.0])
    hooks = TrainerHooks(evaluate=lambda: {"eval/return": next(returns)}, eval_interval=50, progress=False)
    assert "eval_curve" in new_progress()
    old = {"frames": 100, "updates": 0, "wall_time_s": 1.0}  # as restored from a checkpoint without a curve
    trainer = Trainer(lambda total_frames: Batches(total_frames), total_frames=200, progress=old, hooks=hooks)
    trainer.train()
    assert old["eval_curve"] == [[150, -500.0], [200, -300.0]] and old["eval_curve_missing_before"] == 100
    assert expert_eval_curve(old) is None  # the part before frame 100 is unknown without the run's events
    writer = SummaryWriter(str(tmp_path))
    for step, value in ((50, -1100.0), (100, -800.0), (150, -999.0)):  # 150: the killed session's, superseded
        writer.add_scalar("eval/return", value, step)
    writer.close()
    assert expert_eval_curve(old, tmp_path) == [[50, -1100.0], [100, -800.0], [150, -500.0], [200, -300.0]]
    fresh = new_progress()
    assert expert_eval_curve(fresh, tmp_path) == []  # a curve kept from the start is used as it is
