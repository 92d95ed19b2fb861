"""Typed recipe configs (:mod:`torchrl_irl.config.core`) and the groups recipes share (:mod:`.groups`).

Imports only the standard library and PyYAML, so ``--help`` and a bad override are answered before torch loads.
"""

from __future__ import annotations

from functools import cache
from typing import Any

from torchrl_irl.config.core import RENAMED, ConfigError, KeySpec, Schema, group, option, to_dict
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
    """The (cached) :class:`Schema` of a recipe config class; a class may name old keys in ``RENAMED``."""
    return Schema(config_cls, renamed=getattr(config_cls, "RENAMED", None))


def load(config_cls: type, argv: list[str] | tuple[str, ...] = ()) -> Any:
    """Defaults of ``config_cls`` with ``key=value`` overrides (``--debug`` ignored), every leaf checked."""
    return schema_of(config_cls).build([a for a in argv if a != "--debug"])


def flat_config(cfg: Any) -> dict[str, Any]:
    """``{command-line name: value}`` of a typed config (what manifests store and resumes compare)."""
    return schema_of(type(cfg)).by_name(cfg)
