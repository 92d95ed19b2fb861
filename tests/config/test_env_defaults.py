"""Env-aware defaults (torchrl_irl.config.env_defaults): the profile, the one rule table, the refusals, --help."""

from __future__ import annotations

import dataclasses
import logging
import subprocess
import sys
import time
from pathlib import Path

import pytest

from torchrl_irl.config import ConfigError, load, schema_of
from torchrl_irl.config.env_defaults import (
    RECIPE_RULES,
    REFERENCE,
    RULES,
    budget_factor,
    derived_keys,
    profile_env,
)
from torchrl_irl.config.env_profile import DM_CONTROL_PREFIX
from torchrl_irl.config.render import recipe_config_class

ROOT = Path(__file__).resolve().parents[2]


def _config(name: str) -> type:
    return recipe_config_class(ROOT / "recipes" / name / "train.py")


def test_profiles_of_the_families():
    p = profile_env("Pendulum-v1")
    assert (p.family, p.horizon, p.obs_dim, p.action_dim, p.discrete, p.terminates) == (
        REFERENCE.family, REFERENCE.horizon, REFERENCE.obs_dim, REFERENCE.action_dim, False, False
    )  # fmt: skip
    assert budget_factor(p) == 1.0
    ip = profile_env("InvertedPendulum-v5")
    assert (ip.family, ip.horizon, ip.terminates) == ("gymnasium-mujoco", 1000, True)
    assert "terminated at probe step" in ip.termination_evidence
    hopper = profile_env("Hopper-v5")
    assert hopper.terminates and hopper.action_dim == 3
    cheetah = profile_env("HalfCheetah-v5")
    assert not cheetah.terminates and (cheetah.obs_dim, cheetah.action_dim) == (17, 6)
    cart = profile_env("CartPole-v1")
    assert cart.discrete and cart.num_actions == 2 and cart.terminates and cart.horizon == 500
    dm = profile_env("dm_control/cheetah-run")
    assert (dm.family, dm.horizon, dm.obs_dim, dm.action_dim, dm.terminates) == ("dm_control", 1000, 17, 6, False)
    assert profile_env("PointMassNav-v0") is None  # the library's own env: nothing derived


def test_probe_is_deterministic():
    a = profile_env.__wrapped__("InvertedPendulum-v5")
    b = profile_env.__wrapped__("InvertedPendulum-v5")
    assert a == b


def test_dm_control_prefix_matches_physics():
    from torchrl_irl.physics import DM_CONTROL_PREFIX as PHYSICS_PREFIX

    assert DM_CONTROL_PREFIX == PHYSICS_PREFIX


@pytest.mark.parametrize("name", sorted(RECIPE_RULES))
def test_every_rule_gives_the_declared_default_on_the_reference(name):
    cls = _config(name)
    schema = schema_of(cls)
    assert set(RECIPE_RULES[name]) <= set(schema.keys), "a derived key is not a key of the recipe"
    assert all(rule in RULES for rule in RECIPE_RULES[name].values())
    assert schema.by_name(load(cls, [])) == schema.by_name(cls())


def test_derived_values_logged_and_overrides_kept(caplog):
    cls = _config("gail")
    with caplog.at_level(logging.INFO, logger="torchrl_irl.config.env_defaults"):
        cfg = load(cls, ["env=InvertedPendulum-v5", "eval_interval=4096"])
    assert cfg.collector.total_frames == 614_400  # 122880 × 1000/200, whole batches of 2048
    assert cfg.eval.interval == 4096 and cfg.run.checkpoint_interval == 102_400
    assert cfg.reward.absorbing_state is True and cfg.collector.kind == "auto"
    text = caplog.text
    for line in (
        "total_frames=614400: 122880 × 5",
        "eval_interval=4096: set on the command line",
        "absorbing_state=true: the env can terminate",
        "collector=auto: gymnasium-mujoco: auto collects with the lean gymnasium collector",
    ):
        assert line in text, line
    dm = load(cls, ["env=dm_control/cheetah-run"])
    assert dm.collector.kind == "auto" and dm.reward.absorbing_state is False
    assert dm.collector.total_frames % dm.collector.frames_per_batch == 0
    assert load(cls, ["env=HalfCheetah-v5", "total_frames=1e5"]).collector.total_frames == 100_000


def test_discount_follows_the_horizon():
    cls = _config("gail")
    # Pendulum's 0.95 is an effective horizon of 20 steps in 200; CartPole's 500 steps get 50, 1000-step tasks the
    # 100-step cap, a 50-step task keeps the declared discount (never below it)
    for env, gamma in (("Pendulum-v1", 0.95), ("CartPole-v1", 0.98), ("HalfCheetah-v5", 0.99), ("Reacher-v5", 0.95)):
        assert load(cls, [f"env={env}"]).policy.gamma == pytest.approx(gamma, abs=1e-9), env
    assert load(cls, ["env=dm_control/cheetah-run"]).policy.gamma == pytest.approx(0.99, abs=1e-9)
    assert load(cls, ["env=CartPole-v1", "gamma=0.9"]).policy.gamma == 0.9  # given: kept
    line = RULES["discount"].derive(profile_env("InvertedPendulum-v5"), profile_env("Pendulum-v1"), 0.95, {})[1]
    assert "20 × 1000/200" in line and line.endswith("= 100 steps")
    long = dataclasses.replace(profile_env("HalfCheetah-v5"), horizon=5000)
    value, line = RULES["discount"].derive(long, profile_env("Pendulum-v1"), 0.95, {})
    assert value == 0.99 and line.endswith("capped at 100")
    # a recipe tuned on a long-horizon env keeps its gamma there and does not exceed the cap elsewhere
    assert RULES["discount"].derive(profile_env("Hopper-v5"), profile_env("Hopper-v5"), 0.99, {})[0] == 0.99


def test_short_episodes_keep_the_updates_per_episode():
    # Reacher's 50-step episodes: a quarter of Pendulum's 2048-frame batch holds as many episodes (10.2), the budget
    # is whole batches of it, and the discriminator takes 200/50 × 4 steps per batch; no shorter horizon, no change
    for name in ("gail", "airl"):
        cls = _config(name)
        cfg = load(cls, ["env=Reacher-v5"])
        assert (cfg.collector.frames_per_batch, cfg.reward_model.num_updates) == (512, 16), name
        assert cfg.collector.total_frames == 43_520 and cfg.collector.total_frames % 512 == 0
        assert cfg.eval.interval % 512 == 0 and cfg.run.checkpoint_interval % 512 == 0
        for env in ("Pendulum-v1", "CartPole-v1", "InvertedPendulum-v5", "HalfCheetah-v5", "dm_control/cheetah-run"):
            other = load(cls, [f"env={env}"])
            assert (other.collector.frames_per_batch, other.reward_model.num_updates) == (2048, 4), (name, env)
    gail = _config("gail")
    kept = load(gail, ["env=Reacher-v5", "frames_per_batch=2048", "num_discriminator_updates=4"])
    assert (kept.collector.frames_per_batch, kept.reward_model.num_updates) == (2048, 4)
    assert kept.collector.total_frames == 45_056  # whole batches of the batch given
    # a multiple of num_envs, never below one step per env
    assert load(gail, ["env=Reacher-v5", "num_envs=6"]).collector.frames_per_batch == 510
    assert load(gail, ["env=Reacher-v5", "num_envs=1024"]).collector.frames_per_batch == 1024
    pusher = dataclasses.replace(profile_env("HalfCheetah-v5"), horizon=100)
    value, line = RULES["batch"].derive(pusher, REFERENCE, 2048, {"num_envs": 8})
    assert value == 1024 and "2048 × 100/200" in line and "as many episodes" in line
    value, line = RULES["discriminator_steps"].derive(pusher, REFERENCE, 4, {})
    assert value == 8 and "4 × 200/100" in line
    assert RULES["discriminator_steps"].derive(profile_env("Reacher-v5"), profile_env("Reacher-v5"), 4, {})[0] == 4


def test_short_episodes_take_as_many_demo_transitions_as_the_demo_set_allows(tmp_path):
    # Reacher's 50-step episodes: 10 × 200/50 = 40 demos would hold Pendulum's 2000 transitions; the shipped set
    # holds 25 episodes, the cap. Longer episodes, your own demos, or no expert metadata: the declared 10
    import json

    for name in ("gail", "airl"):
        cls = _config(name)
        assert load(cls, ["env=Reacher-v5"]).data.num_demos == 25, name
        for env in ("Pendulum-v1", "CartPole-v1", "HalfCheetah-v5", "dm_control/cheetah-run"):
            assert load(cls, [f"env={env}"]).data.num_demos == 10, (name, env)
    gail = _config("gail")
    assert load(gail, ["env=Reacher-v5", "num_demos=4"]).data.num_demos == 4  # given: kept
    assert load(gail, ["env=Reacher-v5", f"demo_path={tmp_path}"]).data.num_demos == 10
    (tmp_path / "Reacher-v5").mkdir()
    assert load(gail, ["env=Reacher-v5", f"demo_root={tmp_path}"]).data.num_demos == 10  # no metadata to count
    (tmp_path / "Reacher-v5" / "metadata.json").write_text(json.dumps({"env_id": "Reacher-v5", "demo_episodes": 60}))
    assert load(gail, ["env=Reacher-v5", f"demo_root={tmp_path}"]).data.num_demos == 40  # room for all 40
    (tmp_path / "Reacher-v5" / "metadata.json").write_text(json.dumps({"env_id": "Reacher-v5", "demo_episodes": 6}))
    assert load(gail, ["env=Reacher-v5", f"demo_root={tmp_path}"]).data.num_demos == 10  # never below the default
    value, line = RULES["demo_count"].derive(profile_env("Reacher-v5"), REFERENCE, 10, {})
    assert value == 25 and "10 × 200/50 = 40" in line and "capped at the 25 episodes" in line


def test_gcl_discount_spans_the_horizon_on_a_terminating_env():
    # GCL's cost is fitted on whole H-step trajectories, absorbing steps counted undiscounted: on an env that can
    # terminate the sampler's effective horizon is H (CartPole's 0.98 made falling after ~120 steps of a drift the
    # sampler's optimum under a cost that ranks it far below the demos); a non-terminating env keeps the horizon rule
    gcl, gail = _config("gcl"), _config("gail")
    for env, gamma in (("CartPole-v1", 0.998), ("InvertedPendulum-v5", 0.999), ("Pendulum-v1", 0.95)):
        assert load(gcl, [f"env={env}"]).policy.gamma == pytest.approx(gamma, abs=1e-9), env
    assert load(gcl, ["env=HalfCheetah-v5"]).policy.gamma == pytest.approx(0.99, abs=1e-9)  # never terminates
    assert load(gcl, ["env=CartPole-v1", "gamma=0.98"]).policy.gamma == 0.98  # given: kept
    assert load(gail, ["env=CartPole-v1"]).policy.gamma == pytest.approx(0.98, abs=1e-9)  # GAIL: the horizon rule
    value, line = RULES["trajectory_discount"].derive(profile_env("CartPole-v1"), profile_env("Pendulum-v1"), 0.95, {})
    assert value == 0.998 and "= H = 500 steps" in line and "the env can terminate" in line
    assert (
        RULES["trajectory_discount"].derive(profile_env("Pendulum-v1"), profile_env("Pendulum-v1"), 0.95, {})[0] == 0.95
    )


def test_discriminator_batch_fits_the_demos():
    # Reacher's 50-step episodes: GAIL's 10 demos hold 500 transitions (< 512), DAC's 4 hold 200 (< 256)
    gail, dac = _config("gail"), _config("dac")
    assert load(gail, ["env=Reacher-v5", "num_demos=10"]).reward_model.batch_size == 500
    assert load(gail, ["env=Reacher-v5"]).reward_model.batch_size == 512  # 25 demos derived: 1250 transitions
    assert load(gail, ["env=Reacher-v5", "subsample_every=20"]).reward_model.batch_size == 75  # 25 × ceil(50/20)
    assert load(gail, ["env=Pendulum-v1"]).reward_model.batch_size == 512
    assert load(dac, ["env=Reacher-v5"]).reward_model.batch_size == 200
    assert load(gail, ["env=Reacher-v5", "discriminator_batch_size=512"]).reward_model.batch_size == 512  # kept


def test_a_demo_set_too_small_for_the_batch_names_the_recipes_key():
    from torchrl_irl.config.groups import DataConfig
    from torchrl_irl.data.validate import DemoValidationError
    from torchrl_irl.trainers.recipe_builders import load_demos

    with pytest.raises(DemoValidationError, match=r"^discriminator_batch_size: 512 is larger .* \(50 transitions\)"):
        load_demos(DataConfig(num_demos=1), "Reacher-v5", 0, batch_size=512)


def test_refusals_name_the_alternative():
    with pytest.raises(
        ConfigError, match=r"absorbing_state=false: env=InvertedPendulum-v5 can terminate.*allow_variable_horizon=true"
    ):
        load(_config("gail"), ["env=InvertedPendulum-v5", "absorbing_state=false"])
    biased = load(_config("gail"), ["env=InvertedPendulum-v5", "absorbing_state=false", "allow_variable_horizon=true"])
    assert biased.reward.absorbing_state is False and biased.reward.allow_variable_horizon is True
    with pytest.raises(ConfigError, match=r"absorbing_state=false: env=Hopper-v5 can terminate"):
        load(_config("dac"), ["env=Hopper-v5", "absorbing_state=false"])  # DAC's own absorbing_state (default true)
    cartpole = load(_config("dac"), ["env=CartPole-v1"])  # discrete actions: soft Q-learning, accepted
    assert cartpole.collector.total_frames == 30000 and cartpole.reward_model.absorbing_state is True
    with pytest.raises(ConfigError, match=r"collector=lean.*Fix: collector=torchrl"):
        load(_config("dac"), ["env=dm_control/cheetah-run", "collector=lean"])


def test_help_shows_each_rule():
    cls = _config("gail")
    text = schema_of(cls).help("python recipes/gail/train.py")
    for key in derived_keys(cls):
        line = next(i for i, row in enumerate(text.splitlines()) if row.strip().startswith(f"{key} "))
        assert "env-derived" in text.splitlines()[line + 1], key


def test_precheck_refuses_before_torch_loads():
    code = (
        "import runpy, sys\n"
        "sys.argv = ['train.py', 'env=CartPole-v1']\n"
        "try:\n    runpy.run_path('recipes/preference/train.py', run_name='__main__')\n"
        "except SystemExit as e:\n    print(e.code, 'torch' in sys.modules)\n"
    )
    t0 = time.perf_counter()
    out = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True, timeout=60)
    assert out.stdout.split() == ["2", "False"], out.stdout + out.stderr
    assert "preference has no absorbing state" in out.stderr
    assert time.perf_counter() - t0 < 20


def test_gcl_ilqr_completes_terminations_with_absorbing_steps_by_default():
    cls = _config("gcl_ilqr")
    assert load(cls, ["env=InvertedPendulum-v5"]).sampler.allow_variable_horizon is True
    assert load(cls, []).sampler.allow_variable_horizon is False  # Pendulum-v1 never terminates
    kept = load(cls, ["env=InvertedPendulum-v5", "allow_variable_horizon=false"])
    assert kept.sampler.allow_variable_horizon is False


def test_dagger_rounds_sample_as_many_episodes_on_longer_episodes():
    # a round of 1000 steps is five of Pendulum's episodes but one of a 1000-step task's: DAgger's round grows with
    # the horizon (measured: finger-spin's one episode a round left DAgger at 0.70 of its expert); shorter episodes
    # keep the declared round (more episodes per round there, never fewer than declared)
    dagger = _config("dagger")
    for env, frames in (("Pendulum-v1", 1000), ("Reacher-v5", 1000), ("CartPole-v1", 2500), ("Hopper-v5", 5000)):
        assert load(dagger, [f"env={env}"]).collector.frames_per_round == frames, env
    assert load(dagger, ["env=dm_control/finger-spin"]).collector.frames_per_round == 5000
    assert load(dagger, ["env=Hopper-v5", "frames_per_round=1000"]).collector.frames_per_round == 1000  # given: kept
    value, line = RULES["round"].derive(profile_env("Hopper-v5"), REFERENCE, 1000, {})
    assert value == 5000 and "1000 × 1000/200" in line and "as many episodes (5)" in line


def test_iq_learn_batch_fits_a_short_demo_set():
    # one demo episode of Pendulum's 200 steps cannot fill IQ-Learn's declared 256-row expert batch (tuned on
    # CartPole's 500-step episodes): the whole set per step, rather than a refusal of the default command
    iq = _config("iq_learn")
    assert load(iq, ["env=Pendulum-v1"]).iq.batch_size == 200
    assert load(iq, ["env=CartPole-v1"]).iq.batch_size == 256
    assert load(iq, ["env=Pendulum-v1", "num_demos=2"]).iq.batch_size == 256
    assert load(iq, ["env=Pendulum-v1", "batch_size=64"]).iq.batch_size == 64  # given: kept
