"""Typed recipe configs (:mod:`torchrl_irl.config.core`) and the groups recipes share (:mod:`.groups`).

Imports only the standard library and PyYAML, so ``--help`` and a bad override are answered before torch loads.
"""

from __future__ import annotations

from functools import cache
from typing import Any

from torchrl_irl.config.core import RENAMED, ConfigError, KeySpec, Schema, group, option, to_dict
from torchrl_irl.config.env_defaults import apply_env_defaults, check_env_override, derived_keys
from torchrl_irl.config.groups import (
    CollectorConfig,
    DataConfig,
    EnvConfig,
    EvalConfig,
    PolicyConfig,
    PPOConfig,
    RunConfig,
    TRPOConfig,
)

__all__ = [
    "RENAMED",
    "CollectorConfig",
    "ConfigError",
    "DataConfig",
    "EnvConfig",
    "EvalConfig",
    "KeySpec",
    "PPOConfig",
    "PolicyConfig",
    "RunConfig",
    "Schema",
    "TRPOConfig",
    "flat_config",
    "group",
    "load",
    "option",
    "schema_of",
    "to_dict",
]


@cache
def schema_of(config_cls: type) -> Schema:
    """The (cached) :class:`Schema` of a recipe config class; a class may name old keys in ``RENAMED``; the keys
    its recipe derives from the env (:func:`~torchrl_irl.config.env_defaults.derived_keys`) carry their rule."""
    derived = {key: rule.text for key, rule in derived_keys(config_cls).items()}
    return Schema(config_cls, renamed=getattr(config_cls, "RENAMED", None), derived=derived)


def load(config_cls: type, argv: list[str] | tuple[str, ...] = ()) -> Any:
    """Defaults of ``config_cls`` with ``key=value`` overrides (``--debug`` ignored), every leaf checked; the keys
    the recipe derives from the env and the command line does not set are derived, each logged with why
    (:func:`~torchrl_irl.config.env_defaults.apply_env_defaults`), and what the recipe cannot do on the env is
    refused (:class:`ConfigError`)."""
    schema = schema_of(config_cls)
    argv = [a for a in argv if a != "--debug"]
    check_env_override(schema, argv)  # an env the recipe is not written for: named before the keys are parsed
    overrides = schema.parse(argv)
    cfg = schema.from_flat(overrides)
    apply_env_defaults(schema, cfg, set(overrides))
    return cfg


def flat_config(cfg: Any) -> dict[str, Any]:
    """``{command-line name: value}`` of a typed config (what manifests store and resumes compare)."""
    return schema_of(type(cfg)).by_name(cfg)
