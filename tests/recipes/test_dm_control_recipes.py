"""Every env id in every recipe: ``env=dm_control/cheetah-run`` with no other override than a tiny budget.

``collector=auto`` (the default) picks TorchRL's ``Collector`` for dm-control ids (the lean collector steps
gymnasium envs only) and the lean path for gymnasium ids.
"""

from __future__ import annotations

import pytest

from tests.recipes._adversarial import TINY, assert_reward_export
from tests.recipes.gcl.test_gcl_recipe import TINY as GCL_TINY
from torchrl_irl.data import available_experts
from torchrl_irl.trainers.builders import resolve_collector

ENV = "dm_control/cheetah-run"
pytestmark = pytest.mark.skipif(ENV not in available_experts(), reason=f"{ENV} expert not shipped")


def _without(args: list[str], *prefixes: str) -> list[str]:
    return [a for a in args if not a.startswith(prefixes)]


def test_auto_collector_choice():
    assert resolve_collector("auto", ENV) == "torchrl"
    assert resolve_collector("auto", "Pendulum-v1") == "lean"
    assert resolve_collector("torchrl", "Pendulum-v1") == "torchrl"
    with pytest.raises(ValueError, match=r"collector=lean steps gymnasium envs only.*collector=auto"):
        resolve_collector("lean", ENV)
    with pytest.raises(ValueError, match=r"expected one of \('auto', 'lean', 'torchrl', 'multisync', 'ray', 'async'\)"):
        resolve_collector("fast", ENV)


@pytest.mark.parametrize("algo", ["gail", "airl", "gcl"])
def test_adversarial_recipe_on_dm_control(recipe, tmp_path, algo):
    if algo == "gcl":  # one 1000-step episode per env per batch (GCL compares whole trajectories)
        args = _without(GCL_TINY, "env=", "frames_per_batch", "random_episodes", "heldout", "eval_", "checkpoint_")
        args += ["frames_per_batch=2000", "total_frames=2000", "heldout_demos=0", "random_episodes=1"]
        args += ["eval_interval=2000", "checkpoint_interval=2000"]
        frames = 2000
    else:
        args, frames = [*_without(TINY, "env="), "total_frames=512"], 512
    summary = recipe(algo).main([f"env={ENV}", *args, f"log_dir={tmp_path}"])
    assert summary["env"] == ENV and summary["env_steps"] == frames and summary["collector"] == "torchrl"
    assert summary["final_eval_return"] >= 0  # dm-control rewards are in [0, 1] per step
    assert_reward_export(tmp_path / f"{algo}_dm_control_cheetah-run_seed0", frames)


def test_bc_and_dagger_on_dm_control(recipe, tmp_path):
    from tests.recipes.bc.test_bc_recipe import TINY as BC_TINY

    bc = recipe("bc").main(
        [
            f"env={ENV}",
            *_without(BC_TINY, "env=", "final_eval"),
            "num_steps=100",
            "final_eval_episodes=1",
            f"log_dir={tmp_path}",
        ]
    )
    assert bc["env"] == ENV and bc["final_return_mean"] >= 0
    dagger_args = ["num_demos=1", "num_rounds=1", "frames_per_round=200", "num_steps_initial=30"]
    dagger_args += ["num_steps_per_round=20", "batch_size=64", "hidden_sizes=[32,32]", "eval_episodes=1"]
    dagger_args += ["final_eval_episodes=1", "num_threads=1", "eval_bc_baseline=false"]
    dagger = recipe("dagger").main([f"env={ENV}", *dagger_args, f"log_dir={tmp_path}"])
    assert dagger["env"] == ENV and dagger["labelled_steps"] == 1000 + 200  # D_0 (one episode) + one round


def test_dac_on_dm_control_through_the_collector_choice(recipe, tmp_path, caplog):
    """DAC on a dm-control task: collector=auto is TorchRL's Collector (the lean one steps gymnasium envs only); the
    warm-up actor and then SAC's collect through it; a resumed run continues the frame count."""
    import logging

    from tests.recipes.dac.test_dac_recipe import TINY as DAC_TINY

    args = [f"env={ENV}", *_without(DAC_TINY, "env=", "eval_interval", "checkpoint_interval")]
    args += ["eval_interval=300", "checkpoint_interval=150"]
    with caplog.at_level(logging.INFO):
        summary = recipe("dac").main([*args, "total_frames=300", f"log_dir={tmp_path}"])
    assert "collector=auto: dm_control: auto collects with TorchRL's Collector" in caplog.text
    assert summary["env"] == ENV and summary["env_steps"] == 300 and summary["sac_steps"] == 100  # (300-100)*0.5
    assert summary["final_eval_return"] >= 0  # dm-control rewards are in [0, 1] per step
    resumed = recipe("dac").main([*args, "total_frames=400", "resume=true", f"log_dir={tmp_path}"])
    assert resumed["env_steps"] == 400 and resumed["env_steps_this_session"] == 100


def test_sqil_on_dm_control_through_the_collector_choice(recipe, tmp_path, caplog):
    """SQIL on a dm-control task: collector=auto is TorchRL's Collector, switched from the warm-up actor to SAC's."""
    import logging

    from tests.recipes.sqil.test_sqil_recipe import TINY as SQIL_TINY

    with caplog.at_level(logging.INFO):
        summary = recipe("sqil").main([f"env={ENV}", *SQIL_TINY, "total_frames=200", f"log_dir={tmp_path}"])
    assert "collector=auto: dm_control: auto collects with TorchRL's Collector" in caplog.text
    assert summary["env"] == ENV and summary["collector"] == "torchrl" and summary["env_steps"] == 200
    assert summary["learner"] == "sac" and summary["updates"] == 50  # (200 - 100) * 0.5
    assert summary["final_eval_return"] >= 0  # dm-control rewards are in [0, 1] per step
