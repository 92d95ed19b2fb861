"""Every shipped expert loads without its recipe, acts in the factory's env, and meets its quality floor."""

from __future__ import annotations

import pytest
import torch
from torchrl.envs import ExplorationType, set_exploration_type

from torchrl_irl.data import available_experts, load_expert, load_expert_demos, load_metadata, validate_demos
from torchrl_irl.envs import make_env
from torchrl_irl.eval import BatchedEvaluator
from torchrl_irl.networks import make_actor

# The floor column of docs/algorithms/experts.md, written here (not read from the exporter's metadata, which a regressed export rewrites).
REQUIRED = {
    "Pendulum-v1": -200,
    "CartPole-v1": 500,
    "HalfCheetah-v5": 4000,
    "Hopper-v5": 3000,
    "dm_control/cheetah-run": 400,
    "InvertedPendulum-v5": 950,
}
# Full deterministic episodes per env (seconds each on a shared core; cheetah-run has no batched path).
FLOOR_EPISODES = {
    "Pendulum-v1": 50,
    "CartPole-v1": 5,
    "HalfCheetah-v5": 5,
    "Hopper-v5": 20,
    "dm_control/cheetah-run": 3,
    "InvertedPendulum-v5": 5,
}
#: Hopper's expert falls in some episodes (1000-1700 then): its floor is per episode, on this share of them.
HOPPER_SHARE = 0.75
FLOOR_SEED = 0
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


def floor_check(env_id: str, actor) -> tuple[bool, list[float]]:
    """Whether ``actor`` meets ``env_id``'s floor on full, seeded, deterministic episodes (and the returns).

    The mean return must reach the floor, except on Hopper-v5, whose expert falls in some episodes: there at least
    ``HOPPER_SHARE`` of the episodes must reach it. Measured (shipped experts, seeds 0 / 1 / 2 / 3 of this check):
    Pendulum mean of 50 -145.7 / -137.2 / -164.7 / -144.2; Hopper episodes below 3000 out of 20: 4 / 2 / 3 / 2
    (the others 3120-3210, the falls 1020-1680); CartPole 500 always; HalfCheetah 4136-4148; cheetah-run 434-436.
    """
    evaluator = BatchedEvaluator(env_id)
    returns = evaluator(actor, num_episodes=FLOOR_EPISODES[env_id], seed=FLOOR_SEED).returns
    floor = REQUIRED[env_id]
    if env_id == "Hopper-v5":
        ok = sum(r >= floor for r in returns) >= HOPPER_SHARE * len(returns)
    else:
        ok = sum(returns) / len(returns) >= floor
    return ok, returns


@pytest.mark.parametrize("env_id", sorted(set(SHIPPED) & set(REQUIRED)))
def test_shipped_expert_meets_its_floor_on_full_episodes(env_id):
    ok, returns = floor_check(env_id, load_expert(env_id))
    assert ok, f"{env_id} expert below its floor {REQUIRED[env_id]}: returns {returns}"


@pytest.mark.parametrize("env_id", sorted({"Pendulum-v1", "CartPole-v1", "InvertedPendulum-v5"} & set(SHIPPED)))
def test_floor_check_rejects_an_untrained_policy(env_id):
    """The check can fail: an untrained actor of the expert's own architecture is far below the floor."""
    meta = load_metadata(env_id)
    env = make_env(env_id)
    torch.manual_seed(0)
    arch = meta["arch"]
    obs_dim = env.observation_spec["observation"].shape[-1]
    actor = make_actor(env.action_spec, obs_dim, hidden_sizes=tuple(arch["hidden_sizes"]), in_key=arch["in_key"])
    ok, returns = floor_check(env_id, actor)
    assert not ok, returns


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
    if env_id in REQUIRED:  # the exporter's own claim (the experts table); the floor test above measures it
        assert meta["expert_return_mean"] >= REQUIRED[env_id], f"{env_id} expert's metadata below its floor"


def test_missing_expert_has_a_clear_error(tmp_path):
    with pytest.raises(FileNotFoundError, match=r"no expert in .*torchrl-irl expert env=Nope-v0"):
        load_metadata("Nope-v0", root=tmp_path)


def test_every_required_expert_is_shipped():
    missing = sorted(set(REQUIRED) - set(SHIPPED))
    assert not missing, f"experts not shipped: {missing} (python recipes/expert/train.py env=<id>)"
