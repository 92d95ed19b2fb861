"""Issue 13, episodes: one rule for every learner (BC, DAgger, GAIL, AIRL, GCL) on done flags, horizons, the
env the demos were recorded in, and the action dtype."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import pytest
import torch

from torchrl_irl.data import DemoValidationError, load_demos, load_expert_demos, shipped_assets_dir, validate_demos
from torchrl_irl.data.demos import load_demo_spec, save_demos
from torchrl_irl.data.validate import check_episode_structure, spec_summary
from torchrl_irl.envs import make_env

PENDULUM = "Pendulum-v1"
RECIPES = ["bc", "dagger", "gail", "airl", "gcl"]


def _tampered_root(tmp_path: Path, edit) -> Path:
    root = tmp_path / "experts"
    shutil.copytree(shipped_assets_dir() / PENDULUM, root / PENDULUM)
    demo_dir = root / PENDULUM / "demos"
    demos = load_demos(demo_dir)
    demos = edit(demos)
    save_demos(demos, demo_dir, spec=load_demo_spec(demo_dir), validate=False)  # planted: bad on purpose
    return root


def _mid_episode_done(demos):
    demos["next", "done"][50] = True
    demos["next", "truncated"][50] = True
    return demos


def _merge_two_episodes(demos):
    """Episodes 0 and 1 (200 steps each) become one 400-step episode of a 200-step env."""
    ep, step = demos["episode"], demos["step"]
    first = ep == 0
    second = ep == 1
    demos["next", "done"][first & (step == 199)] = False
    demos["next", "truncated"][first & (step == 199)] = False
    demos["step"][second] += 200
    demos["episode"][second] = 0
    return demos


def _float64_actions(demos):
    demos["action"] = demos["action"].to(torch.float64) + 1e-12
    return demos


def test_done_mid_episode_is_refused(demos):
    demos["next", "done"][5] = True
    demos["next", "truncated"][5] = True
    with pytest.raises(DemoValidationError, match="episode 0 has \\('next','done'\\) set at transition 5"):
        check_episode_structure(demos)


def test_done_must_be_terminated_or_truncated(demos):
    demos["next", "done"][5] = True
    with pytest.raises(DemoValidationError, match="done must be terminated \\| truncated"):
        check_episode_structure(demos)


def test_interleaved_episode_is_refused(demos):
    demos = torch.cat([demos[:10], demos[200:210], demos[10:200]], 0)
    with pytest.raises(DemoValidationError, match="resumes at transition 20 after other episodes"):
        check_episode_structure(demos)


def test_episode_longer_than_the_time_limit_is_refused(demos):
    demos = _merge_two_episodes(demos)
    check_episode_structure(demos)  # fine without a limit
    with pytest.raises(DemoValidationError, match="episode 0 has 400 steps, more than the env's time limit of 200"):
        validate_demos(demos, env=make_env(PENDULUM), max_episode_steps=200)


def test_action_dtype_one_rule(demos):
    env = make_env(PENDULUM)
    exact = demos.clone()
    exact["action"] = exact["action"].to(torch.float64)  # float32 values in float64: a lossless cast
    assert validate_demos(exact, env=env)["action"].dtype == getattr(torch, spec_summary(env)["action_dtype"])
    with pytest.raises(DemoValidationError, match="dtype torch.float64.*would lose precision"):
        validate_demos(_float64_actions(demos.clone()), env=env)


def test_demos_recorded_for_another_env_are_refused(tmp_path):
    root = tmp_path / "experts"
    shutil.copytree(shipped_assets_dir() / PENDULUM, root / PENDULUM)
    spec_file = root / PENDULUM / "demos" / "demo_spec.json"
    spec = json.loads(spec_file.read_text())
    demos = load_demos(root / PENDULUM / "demos")
    save_demos(demos, root / PENDULUM / "demos", spec={**spec, "env_id": "InvertedPendulum-v5"})
    with pytest.raises(
        DemoValidationError, match="recorded in env 'InvertedPendulum-v5', loaded for env 'Pendulum-v1'"
    ):
        load_expert_demos(PENDULUM, root=root)
    with pytest.raises(DemoValidationError, match="recorded in env 'InvertedPendulum-v5'"):
        load_demos(root / PENDULUM / "demos", env_id=PENDULUM)
    save_demos(demos, root / PENDULUM / "demos", spec={**spec, "observation_shape": [4]})
    with pytest.raises(DemoValidationError, match="stored spec observation_shape=\\[4\\]"):
        load_expert_demos(PENDULUM, root=root)


@pytest.mark.parametrize("recipe_name", RECIPES)
@pytest.mark.parametrize(
    ("edit", "message"),
    [
        (_mid_episode_done, "set at transition 50, before its last step"),
        (_merge_two_episodes, "has 400 steps, more than the env's time limit of 200"),
        (_float64_actions, "dtype torch.float64.*would lose precision"),
    ],
    ids=["done-mid-episode", "400-step-episode", "float64-actions"],
)
def test_every_learner_refuses_the_same_bad_demos(tmp_path, recipe_module, recipe_name, edit, message):
    root = _tampered_root(tmp_path, edit)
    with pytest.raises(DemoValidationError, match=message):
        recipe_module(recipe_name).main(
            [f"env={PENDULUM}", "num_demos=2", f"demo_root={root}", f"log_dir={tmp_path / 'runs'}"]
        )


def test_missing_expert_for_an_unknown_env_id_says_gymnasium_does_not_know_it(tmp_path, recipe_module):
    with pytest.raises(FileNotFoundError, match="gymnasium does not know this id.*HalfCheetah-v5.*no expert in"):
        recipe_module("gail").main(["env=HalfCheeta-v5", f"log_dir={tmp_path}"])
    with pytest.raises(FileNotFoundError) as err:
        recipe_module("gail").main(["env=Pusher-v5", f"log_dir={tmp_path}"])  # no expert ships for it
    assert "gymnasium does not know" not in str(err.value) and "no expert in" in str(err.value)


def test_gail_runs_on_the_papers_subsampled_demos(tmp_path, recipe_module):
    """subsample_every=20 (the GAIL paper) drops most episodes' last step: the set was validated whole at load,
    so the subsample is not refused for it (it was, on main before this change)."""
    from tests.reliability.conftest import GAIL_TINY

    tiny = [a for a in GAIL_TINY if not a.startswith("discriminator_batch_size=")]  # a key is given once
    summary = recipe_module("gail").main(
        [*tiny, "subsample_every=20", "discriminator_batch_size=16", "total_frames=256", f"log_dir={tmp_path}"]
    )
    assert summary["env_steps"] == 256 and summary["demo_transitions"] == 20
