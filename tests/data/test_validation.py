"""Every bad demonstration input gets an error naming the key, expected vs actual, and the fix."""

from __future__ import annotations

import pytest
import torch

from torchrl_irl.data import DemoValidationError, infer_truncation, validate_demos
from torchrl_irl.data.validate import spec_summary
from torchrl_irl.envs import make_env


@pytest.fixture(scope="module")
def pendulum_spec():
    return spec_summary(make_env("Pendulum-v1"))


def test_valid_demos_pass(demos, pendulum_spec):
    out = validate_demos(demos, spec=pendulum_spec)
    assert (out == demos).all()


def test_empty_set(demos):
    with pytest.raises(DemoValidationError, match=r"empty \(0 transitions, 0 episodes\).*collect_demos"):
        validate_demos(demos[:0], source="x/demos")


def test_wrong_observation_shape(demos, pendulum_spec):
    bad = demos.clone()
    bad.set("observation", torch.zeros(bad.numel(), 4))
    bad.set(("next", "observation"), torch.zeros(bad.numel(), 4))
    with pytest.raises(DemoValidationError, match=r"'observation' has per-step shape \[4\], the env expects \[3\]"):
        validate_demos(bad, spec=pendulum_spec)


def test_lossy_dtype_refused_lossless_cast(demos):
    lossless = demos.clone()
    lossless.set("observation", lossless["observation"].double())
    out = validate_demos(lossless)
    assert out["observation"].dtype == torch.float32
    assert lossless["observation"].dtype == torch.float64  # cast on a copy, never in place
    lossy = demos.clone()
    lossy.set("observation", lossy["observation"].double() + 1e-12)
    with pytest.raises(DemoValidationError, match=r"'observation' has dtype torch.float64, expected float32.*lose"):
        validate_demos(lossy)


@pytest.mark.parametrize("value", [float("nan"), float("inf")])
def test_nan_and_inf(demos, value):
    bad = demos.clone()
    bad["observation"][17, 1] = value
    with pytest.raises(DemoValidationError, match=r"'observation' holds 1 NaN/inf values \(first at transition 17\)"):
        validate_demos(bad)
    bad = demos.clone()
    bad["action"][5, 0] = value
    with pytest.raises(DemoValidationError, match=r"'action' holds 1 NaN/inf .*transition 5"):
        validate_demos(bad)


def test_discrete_vs_continuous_mismatch(demos, pendulum_spec):
    bad = demos.clone()
    bad.set("action", torch.zeros(bad.numel(), 1, dtype=torch.int64))
    with pytest.raises(DemoValidationError, match=r"'action' is discrete .*the env's actions are continuous"):
        validate_demos(bad, spec=pendulum_spec)
    cartpole = spec_summary(make_env("CartPole-v1"))
    with pytest.raises(DemoValidationError, match=r"'action' is continuous .*the env's actions are discrete"):
        validate_demos(demos.clone(), spec=cartpole)


def test_actions_out_of_bounds(demos, pendulum_spec, caplog):
    few = demos.clone()
    few["action"][3] = 2.5  # 1 of 600 outside [-2, 2]: clamped with a warning
    out = validate_demos(few, spec=pendulum_spec)
    assert out["action"].max() <= 2.0
    assert "outside the bounds" in caplog.text
    many = demos.clone()
    many["action"][:100] = 3.0
    with pytest.raises(DemoValidationError, match=r"100 of 600 actions \(16.67%\) outside the bounds"):
        validate_demos(many, spec=pendulum_spec)


def test_missing_truncation_flag(demos):
    bad = demos.clone()
    del bad["next", "truncated"]
    with pytest.raises(DemoValidationError, match=r"\('next', 'truncated'\) is missing.*infer_truncation"):
        validate_demos(bad)
    fixed = infer_truncation(bad, max_episode_steps=200)
    assert torch.equal(fixed["next", "truncated"], demos["next", "truncated"])
    validate_demos(fixed)


def test_fewer_transitions_than_batch(demos):
    with pytest.raises(DemoValidationError, match=r"demo_batch_size: 601 is larger than the demonstration set \(600"):
        validate_demos(demos, batch_size=601)


def test_unfinished_episode(demos):
    with pytest.raises(DemoValidationError, match=r"episode 2 ends at transition 549 without \('next','done'\)"):
        validate_demos(demos[:550])


def test_missing_required_key(demos):
    bad = demos.clone()
    del bad["action"]
    with pytest.raises(DemoValidationError, match=r"required key 'action' is missing"):
        validate_demos(bad)


def test_batched_rollout_is_read_row_by_row(demos):
    # [3, 200]: three envs' rollouts side by side; without episode ids they come from ('next','done')
    batched = demos.exclude("episode", "step").reshape(3, 200)
    out = validate_demos(batched)
    assert out.shape == (600,) and torch.equal(out["episode"], demos["episode"])
    assert torch.equal(out["step"], demos["step"])
    with pytest.raises(DemoValidationError, match=r"batch size \[\]"):
        validate_demos(demos[0])
