"""The untyped recipe schema: types from config.yaml defaults, choices from comments, ranges by key name.

Recipes with a typed ``Config`` (:mod:`torchrl_irl.config`) are checked by ``tests/config``; the GAIL cases here
read the flat config.yaml GAIL had before it was typed (``fixtures/untyped_gail_config.yaml``).
"""

from __future__ import annotations

from pathlib import Path

import pytest
from omegaconf import OmegaConf

from torchrl_irl.config.render import typed_recipes
from torchrl_irl.config_schema import ConfigError, ConfigSchema
from torchrl_irl.trainers import load_config

ROOT = Path(__file__).resolve().parents[2]
TYPED = {p.parent for p in typed_recipes(ROOT / "recipes")}
CONFIGS = sorted(p for p in (ROOT / "recipes").glob("*/config.yaml") if p.parent not in TYPED)
UNTYPED_GAIL = Path(__file__).with_name("fixtures") / "untyped_gail_config.yaml"


@pytest.mark.parametrize("path", CONFIGS, ids=lambda p: p.parent.name)
def test_every_recipe_default_passes_its_schema_and_every_key_is_typed(path):
    schema = ConfigSchema.from_yaml(path)
    schema.check(OmegaConf.load(path))
    untyped = [k for k, spec in schema.keys.items() if spec.type == "any"]
    assert not untyped, f"{path}: keys with a null default and no type in NULLABLE: {untyped}"


@pytest.fixture(scope="module")
def gail() -> ConfigSchema:
    return ConfigSchema.from_yaml(UNTYPED_GAIL)


@pytest.mark.parametrize(
    ("override", "value"),
    [
        ("seed=3", 3),
        ("lr=1e-3", 1e-3),
        ("lr=1", 1.0),
        ("resume=true", True),
        ("resume=False", False),
        ("hidden_sizes=[8,8]", [8, 8]),
        ("reward_clip=null", None),
        ("reward_clip=5", 5.0),
        ("run_name=007", "007"),
        ("policy_optimizer=ppo", "ppo"),
        ("resume_override=[seed,max_kl]", ["seed", "max_kl"]),
        ("gamma=1", 1.0),
    ],
)
def test_accepted_overrides_are_converted(gail, override, value):
    key = override.split("=")[0]
    got = gail.parse_overrides([override])[key]
    assert got == value and type(got) is type(value)


@pytest.mark.parametrize(
    ("override", "message"),
    [
        ("resume=maybe", "resume: expected a boolean: true or false, got resume=maybe"),
        ("resume=yes", "expected a boolean"),
        ("resume=1", "expected a boolean"),
        ("total_frames=-5", "total_frames: expected int, in \\[1, inf\\), got total_frames=-5 \\(out of range\\)"),
        ("total_frames=0", "out of range"),
        ("total_frames=abc", "total_frames: expected an integer"),
        ("total_frames=1e6", "total_frames: expected an integer"),
        ("seed=1.5", "seed: expected an integer"),
        ("seed=-1", "out of range"),
        ("hidden_sizes=abc", "hidden_sizes: expected a list"),
        ("hidden_sizes=[64,", "does not parse"),
        ("hidden_sizes=[64,0]", "positive integers"),
        ("hidden_sizes=[64,1.5]", "a list of ints"),
        ("lr=0", "out of range"),
        ("lr=nan", "finite number"),
        ("gamma=1.5", "gamma: expected float, in \\(0, 1\\]"),
        ("policy_optimizer=pop", "did you mean policy_optimizer=ppo"),
        ("max_kl=abc", "expected a number"),
        ("env=null", "not null"),
        ("num_demo=3", "unknown config key.*Did you mean num_demos"),
        ("seed", "expected key=value"),
    ],
)
def test_refused_overrides_name_key_value_and_expectation(gail, override, message):
    with pytest.raises(ConfigError, match=message):
        gail.parse_overrides([override])


def test_choices_come_from_the_comment_only_when_unambiguous():
    from tests.recipes.conftest import load_recipe
    from torchrl_irl.config import schema_of

    dagger = schema_of(load_recipe("dagger").Config).keys  # typed: the choices are the Literal's
    assert dagger["selection"].choices == ("return", "agreement")
    assert dagger["beta_schedule"].choices == ("constant", "linear", "exponential", "expert_first")
    maxent = schema_of(load_recipe("maxent").Config).keys
    assert maxent["features"].choices is None  # choices depend on another key (';'): left to the recipe


def test_load_config_applies_the_schema_and_keeps_struct(tmp_path):
    cfg = load_config(UNTYPED_GAIL, ["lr=1", "seed=2"])
    assert cfg.lr == 1.0 and isinstance(cfg.lr, float) and cfg.seed == 2
    with pytest.raises(ValueError, match="unknown config key"):
        load_config(UNTYPED_GAIL, ["nope=1"])


def test_help_lists_type_default_and_comment(gail):
    text = gail.help("recipes/gail/train.py")
    for key, spec in gail.keys.items():
        line = next(line for line in text.splitlines() if line.startswith(f"  {key} "))
        assert spec.describe() in line and "default " in line, line
        if spec.comment:
            assert spec.comment in line, line


def test_gps_dual_lr_zero_is_the_documented_penalty_only_run():
    """docs/algorithms/gps.md and config document ``dual_lr=0`` (no dual step); it must pass the schema, a negative step not."""
    from tests.recipes.conftest import load_recipe
    from torchrl_irl.config import ConfigError as TypedConfigError
    from torchrl_irl.config import schema_of

    gps = schema_of(load_recipe("gps").Config)
    assert gps.build(["dual_lr=0"]).dual.dual_lr == 0.0
    with pytest.raises(TypedConfigError, match="dual_lr"):
        gps.build(["dual_lr=-0.5"])
    with pytest.raises(TypedConfigError, match="lr"):  # other learning rates stay strictly positive
        gps.build(["lr=0"])
