"""recipes/gail and recipes/airl: the policy entropy bonus ``entropy_coeff`` (GAIL's λH(π)) reaches the policy loss.

PPO: ClipPPOLoss's ``entropy_bonus``/``entropy_coeff`` (a positive value leaves the tensor fast path); TRPO: the
surrogate's ``c_H · H(π)`` of TRPOLoss. 0 (the default) keeps both off.
"""

from __future__ import annotations

from pathlib import Path

import pytest
import torch

from tests.recipes._adversarial import TINY, read_component
from tests.recipes.conftest import load_recipe
from torchrl_irl.config import load
from torchrl_irl.data import available_experts
from torchrl_irl.envs import make_env
from torchrl_irl.trainers.builders import make_actor_critic, make_policy_update

pytestmark = pytest.mark.skipif("Pendulum-v1" not in available_experts(), reason="Pendulum-v1 expert not shipped")

SMALL = [*TINY, "discriminator_hidden_sizes=[16,16]", "total_frames=256"]  # one batch
LOG_STD = "module.0.module.1.state_independent_scale"  # the actor's state-independent log-std (scale = exp)


def _policy_loss(algo: str, overrides: list[str]):
    cfg = load(load_recipe(algo).Config, [*TINY, *overrides])
    env = make_env(cfg.env.id)
    try:
        actor, critic = make_actor_critic(cfg.policy, env.action_spec, env.observation_spec["observation"].shape[-1])
    finally:
        env.close()
    return make_policy_update(cfg.policy, cfg.ppo, cfg.trpo, actor, critic, generator=torch.Generator().manual_seed(0))


@pytest.mark.parametrize("algo", ["gail", "airl"])
def test_entropy_coeff_reaches_the_policy_loss(algo):
    update, parts = _policy_loss(algo, ["policy_optimizer=ppo", "entropy_coeff=0.01"])
    loss = parts["policy_loss"]
    assert loss.entropy_bonus and float(loss.entropy_coeff) == pytest.approx(0.01)
    assert not update.fast and update.fast_reason == "entropy_bonus=True"  # the TensorDict path computes the bonus
    update, parts = _policy_loss(algo, ["policy_optimizer=ppo"])  # the default: off, fast path kept
    assert not parts["policy_loss"].entropy_bonus and update.fast
    _, parts = _policy_loss(algo, ["policy_optimizer=trpo", "entropy_coeff=0.01"])
    assert parts["policy_loss"].entropy_coeff == pytest.approx(0.01)
    _, parts = _policy_loss(algo, ["policy_optimizer=trpo"])
    assert parts["policy_loss"].entropy_coeff == 0.0


def _one_batch(recipe, tmp_path: Path, optimizer: str, coeff: float, tag: str = "") -> tuple[dict, dict]:
    log_dir = tmp_path / f"{optimizer}_{coeff}{tag}"
    recipe("gail").main([*SMALL, f"policy_optimizer={optimizer}", f"entropy_coeff={coeff}", f"log_dir={log_dir}"])
    run_dir = log_dir / "gail_Pendulum-v1_seed0"
    return read_component(run_dir, "actor"), read_component(run_dir, "policy_loss")


def test_gail_ppo_entropy_bonus_changes_the_update(recipe, tmp_path):
    """Same seed, same batch: entropy_coeff=0.5 gives other actor parameters than 0 (which repeats bitwise), and the
    run's ClipPPOLoss (checkpointed) holds the recipe's value."""
    off, loss_off = _one_batch(recipe, tmp_path, "ppo", 0.0)
    again, _ = _one_batch(recipe, tmp_path, "ppo", 0.0, tag="_again")
    assert all(torch.equal(off[k], again[k]) for k in off)  # so a difference below is the bonus, not noise
    on, loss_on = _one_batch(recipe, tmp_path, "ppo", 0.5)
    assert float(loss_off["entropy_coeff"]) == 0.0 and float(loss_on["entropy_coeff"]) == pytest.approx(0.5)
    assert off.keys() == on.keys()
    assert any(not torch.equal(off[k], on[k]) for k in off), "entropy_coeff=0.5 left the PPO update unchanged"


def test_gail_trpo_entropy_bonus_widens_the_policy(recipe, tmp_path):
    """TRPO's bonus is the base Gaussian's entropy, increasing in the log-std: with c_H = 0.5 one step raises the
    log-std above where the same step without the bonus leaves it."""
    off, _ = _one_batch(recipe, tmp_path, "trpo", 0.0)
    on, _ = _one_batch(recipe, tmp_path, "trpo", 0.5)
    assert on[LOG_STD].mean() > off[LOG_STD].mean() + 0.05, (on[LOG_STD], off[LOG_STD])


@pytest.mark.parametrize("algo", ["gail", "airl"])
def test_negative_entropy_coeff_is_refused_naming_the_key(recipe, tmp_path, algo):
    with pytest.raises(ValueError, match="entropy_coeff"):
        recipe(algo).main([*SMALL, "entropy_coeff=-0.01", f"log_dir={tmp_path}"])
    assert not any(tmp_path.iterdir())  # refused before any run directory is made
