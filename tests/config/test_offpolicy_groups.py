"""The groups DAC and SQIL share (:mod:`torchrl_irl.config.offpolicy`): one collector group and one learner group,
each recipe with its own defaults (unchanged, in the config classes and in ``--help``), and the one check that
refuses a changed key of the learner the env's actions do not train, for both recipes."""

from __future__ import annotations

from dataclasses import dataclass, field

import pytest

from tests.recipes.conftest import load_recipe
from torchrl_irl.config import ConfigError, group, load, schema_of
from torchrl_irl.config.offpolicy import OffPolicyCollectorConfig, SACConfig, check_learner_keys
from torchrl_irl.config.sqil import SQILLearnerConfig

#: Each recipe's declared collector and learner defaults, as they were when the groups were separate classes.
DEFAULTS = {
    "sqil": {
        "collector": {"kind": "auto", "num_envs": 1, "frames_per_batch": 50, "total_frames": 6000,
                      "init_random_frames": 500},
        "learner": {"utd_ratio": 1.0, "buffer_size": 100000, "batch_size": 128, "demo_fraction": 0.5,
                    "hidden_sizes": [64, 64], "activation": "relu", "gamma": 0.99, "tau": 0.005, "lr": 1.0e-3,
                    "alpha_init": 1.0, "sac_fast_path": True, "soft_q_alpha": 0.01, "absorbing_state": True,
                    "allow_variable_horizon": False},
    },
    "dac": {
        "collector": {"kind": "auto", "num_envs": 1, "frames_per_batch": 50, "total_frames": 12000,
                      "init_random_frames": 1000},
        "sac": {"utd_ratio": 1.0, "buffer_size": 100000, "batch_size": 256, "hidden_sizes": [256, 256],
                "activation": "relu", "gamma": 0.99, "tau": 0.005, "lr": 3.0e-4, "alpha_init": 1.0,
                "sac_fast_path": True, "soft_q_alpha": 0.01},
    },
}  # fmt: skip


@pytest.mark.parametrize("name", sorted(DEFAULTS))
def test_each_recipe_keeps_its_defaults_in_the_shared_groups(name):
    cls = load_recipe(name).Config
    cfg = cls()
    assert type(cfg.collector) is OffPolicyCollectorConfig  # one collector group for both recipes
    schema = schema_of(cls)
    for grp, expected in DEFAULTS[name].items():
        assert isinstance(getattr(cfg, grp), SACConfig) or grp == "collector"
        got = {path.split(".", 1)[1]: v for path, v in schema.flatten(cfg).items() if path.startswith(f"{grp}.")}
        assert got == expected, grp
    help_lines = {line.split()[0]: line for line in schema.help("train.py").splitlines() if line.startswith("  ")}
    for grp, expected in DEFAULTS[name].items():
        for key, value in expected.items():
            spec = schema.paths[f"{grp}.{key}"]
            shown = str(value).lower() if isinstance(value, bool) else str(value).replace(" ", "")
            assert f" default {shown}" in help_lines[spec.name], help_lines[spec.name]


def test_sqil_learner_is_the_shared_learner_plus_its_replay_keys():
    shared, own = set(SACConfig.__dataclass_fields__), set(SQILLearnerConfig.__dataclass_fields__)
    assert shared < own and own - shared == {"demo_fraction", "absorbing_state", "allow_variable_horizon"}


def test_group_defaults_copy_lists_per_instance():
    @dataclass
    class Config:
        learner: SACConfig = group(SACConfig, hidden_sizes=[8, 8])
        other: SACConfig = field(default_factory=SACConfig)

    a, b = Config(), Config()
    a.learner.hidden_sizes.append(8)
    assert b.learner.hidden_sizes == [8, 8]


@pytest.mark.parametrize(("name", "algo"), [("dac", "DAC"), ("sqil", "SQIL")])
def test_load_refuses_the_other_learners_keys_for_both_recipes(name, algo):
    cls = load_recipe(name).Config
    with pytest.raises(ConfigError, match=rf"^alpha_init=0.3: CartPole-v1 has 2 discrete actions, where {algo}'s"):
        load(cls, ["env=CartPole-v1", "alpha_init=0.3"])
    with pytest.raises(ConfigError, match=rf"^soft_q_alpha=0.1: Pendulum-v1 has continuous actions, where {algo}'s"):
        load(cls, ["env=Pendulum-v1", "soft_q_alpha=0.1"])
    load(cls, ["env=CartPole-v1", "soft_q_alpha=0.1", "alpha_init=1.0"])  # the learner's own key; a default
    load(cls, ["env=Pendulum-v1", "alpha_init=0.3", "activation=tanh"])


def test_the_check_compares_with_the_recipes_declared_defaults():
    declared = SACConfig(alpha_init=0.5)
    check_learner_keys("X", "CartPole-v1", SACConfig(alpha_init=0.5), discrete=True, declared=declared)
    with pytest.raises(ConfigError, match=r"alpha_init=1.0: .*leave alpha_init at the default \(alpha_init=0.5;"):
        check_learner_keys("X", "CartPole-v1", SACConfig(), discrete=True, declared=declared)
    with pytest.raises(ConfigError, match=r"^activation=tanh, sac_fast_path=False: .*does not read them") as err:
        check_learner_keys("X", "CartPole-v1", SACConfig(activation="tanh", sac_fast_path=False), discrete=True)
    assert "\n" not in str(err.value)
