"""Every shipped expert loads without its recipe, acts in the factory's env, and meets its quality floor."""

from __future__ import annotations

import pytest
import torch
from torchrl.envs import ExplorationType, set_exploration_type

from torchrl_irl.data import available_experts, load_expert, load_expert_demos, load_metadata, validate_demos
from torchrl_irl.envs import make_env

REQUIRED = {
    "Pendulum-v1": -200,
    "CartPole-v1": 500,
    "HalfCheetah-v5": 4000,
    "Hopper-v5": 3000,
    "dm_control/cheetah-run": 400,
}
SHIPPED = available_experts()
META_KEYS = (
    "env_id",
    "versions",
    "seed",
    "frames",
    "command",
    "wall_time_s",
    "expert_return_mean",
    "expert_return_std",
    "expert_eval_episodes",
    "random_return_mean",
)


@pytest.mark.parametrize("env_id", SHIPPED)
def test_shipped_expert_loads_and_acts(env_id):
    env = make_env(env_id, seed=0)
    actor = load_expert(env_id, env=env)
    with set_exploration_type(ExplorationType.DETERMINISTIC):
        td = env.rollout(20, actor)
    assert td.shape[0] >= 1
    assert env.action_spec.is_in(td["action"][0])


@pytest.mark.parametrize("env_id", SHIPPED)
def test_shipped_metadata_and_demos(env_id):
    meta = load_metadata(env_id)
    for key in META_KEYS:
        assert key in meta, key
    assert meta["expert_eval_episodes"] >= 10
    for lib in ("gymnasium", "mujoco", "torchrl"):
        assert lib in meta["versions"]
    demos = load_expert_demos(env_id)
    validate_demos(demos, env=make_env(env_id))
    assert int(torch.unique(demos["episode"]).numel()) == meta["demo_episodes"] >= 25
    if env_id in REQUIRED:
        assert meta["expert_return_mean"] >= REQUIRED[env_id], f"{env_id} expert below its floor"


def test_missing_expert_has_a_clear_error(tmp_path):
    with pytest.raises(FileNotFoundError, match=r"no shipped expert.*python recipes/expert/train.py env=Nope-v0"):
        load_metadata("Nope-v0", root=tmp_path)


def test_every_required_expert_is_shipped():
    missing = sorted(set(REQUIRED) - set(SHIPPED))
    assert not missing, f"experts not shipped: {missing} (python recipes/expert/train.py env=<id>)"
