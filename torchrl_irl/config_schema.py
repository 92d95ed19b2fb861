"""Typed, range-checked recipe configs: a schema derived from each ``config.yaml`` plus explicit ranges.

Each key's type comes from its default in ``config.yaml`` (``int``, ``float``, ``bool``, ``str``, a list of
ints); keys whose default is ``null`` get their type from :data:`NULLABLE`; string keys whose comment lists
the choices (``# trpo (...) | ppo (...)``) accept only those; ranges come from :func:`_range` by key name
(counts and budgets ``>= 1``, seeds ``>= 0``, learning rates ``> 0``, discounts in ``(0, 1]``...).

Overrides are checked one by one on their raw text, before anything heavy is imported: booleans accept only
``true``/``false``, ints refuse ``1.5`` and ``abc``, lists must parse as lists of the right element type.
Every refusal is a :class:`ConfigError` naming the key, the value, what was expected and the fix.

Example:
    >>> from torchrl_irl.config_schema import ConfigSchema
    >>> schema = ConfigSchema.from_yaml("tests/reliability/fixtures/untyped_gail_config.yaml")
    >>> schema.parse_overrides(["seed=3", "hidden_sizes=[8,8]"])
    {'seed': 3, 'hidden_sizes': [8, 8]}
"""

from __future__ import annotations

import difflib
import math
import os
import re
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml
from omegaconf import OmegaConf

__all__ = ["NULLABLE", "ConfigError", "ConfigSchema", "KeySpec"]


from torchrl_irl.config.core import ConfigError  # noqa: E402 - one error class for both config readers

# keys whose default is null: the type of a non-null value
NULLABLE: dict[str, str] = {
    "beta": "float",
    "beta_start": "float",
    "beta_end": "float",
    "beta_p": "float",
    "reward_clip": "float",
    "frames_per_batch": "int",
    "horizon": "int",
    "num_objects": "int",
    "total_frames": "int",
    "max_episode_steps": "int",
    "checkpoint_dir": "str",
    "demo_root": "str",
    "demo_path": "str",
    "run_name": "str",
    "export_dir": "str",
    "num_workers": "int",
    "collector": "str",
    "ray_address": "str",
    "dual_lr": "float",
    "video_max_steps": "int",
    "reward_from": "str",
    "reward_form": "str",
    "sampler": "str",
    "ilqr_conditions": "int",
    "ilqr_samples_per_condition": "int",
    "ilqr_iterations": "int",
    "ilqr_temperature": "float",
    "ilqr_max_std": "float",
    "ilqr_init": "str",
    "stop_at_score": "float",
}
# lists of names (not sizes)
_STR_LISTS = {"resume_override"}
_INT_AT_LEAST_1 = re.compile(
    r"^(num_(?!steps_initial$).*|total_frames|num_steps|frames_per_.*|.*_interval|.*batch_size|.*_epochs|"
    r".*_episodes|.*_iters|subsample_every|horizon|grid_size|buffer_size|max_episode_steps|stop_patience)$"
)
_FLOAT_POSITIVE = re.compile(
    r"^(lr|(?!dual_lr$).*_lr|max_kl|clip_epsilon|damping|tau|noise_std|goal_radius|utd_ratio)$"
)
_FLOAT_NONNEG = re.compile(
    r"^(dual_lr|.*_coeff|.*_weight|weight_decay|cost_weight_decay|reward_l2|l2_coeff|agreement_tol|"
    r"epsilon|wind|action_bound_eps|cg_residual_tol|max_grad_norm|.*_max_grad_norm|reward_clip)$"
)
_UNIT_OPEN_CLOSED = re.compile(r"^(gamma|gae_lambda|discount)$")  # (0, 1]
_UNIT_CLOSED = re.compile(r"^(beta|beta_start|beta_end|backtrack_coeff)$")  # [0, 1]
_UNIT_OPEN = re.compile(r"^(val_fraction)$")  # (0, 1)


@dataclass
class KeySpec:
    """One config key: its type (``int``, ``float``, ``bool``, ``str``, ``list[int]``, ``list[str]``, ``any``)."""

    name: str
    type: str
    default: Any
    nullable: bool = False
    choices: tuple[str, ...] | None = None
    comment: str = ""
    low: float | None = None
    high: float | None = None
    low_open: bool = False
    high_open: bool = False

    def describe(self) -> str:
        t = self.type + (" | null" if self.nullable else "")
        if self.choices:
            t = " | ".join(self.choices)
        if self.low is not None or self.high is not None:
            lo = "" if self.low is None else f"{'(' if self.low_open else '['}{self.low:g}"
            hi = "" if self.high is None else f"{self.high:g}{')' if self.high_open else ']'}"
            t += f", in {lo or '(-inf'}, {hi or 'inf)'}"
        return t


def _range(name: str, type_: str) -> dict[str, Any]:
    if type_ == "int":
        if name == "seed":
            return {"low": 0}
        if _INT_AT_LEAST_1.match(name):
            return {"low": 1}
        return {"low": 0}
    if type_ == "float":
        if _FLOAT_POSITIVE.match(name):
            return {"low": 0, "low_open": True}
        if _FLOAT_NONNEG.match(name):
            return {"low": 0}
        if _UNIT_OPEN_CLOSED.match(name):
            return {"low": 0, "high": 1, "low_open": True}
        if _UNIT_CLOSED.match(name):
            return {"low": 0, "high": 1}
        if _UNIT_OPEN.match(name):
            return {"low": 0, "high": 1, "low_open": True, "high_open": True}
    if type_ == "list[int]":
        return {"low": 1}
    return {}


def _choices(default: Any, comment: str) -> tuple[str, ...] | None:
    """``a (...) | b: ... | c`` -> ``(a, b, c)``; the first part may lead in with prose (``criterion: a``).

    ``None`` (no choices enforced) unless every part yields an identifier and the default is among them; a
    comment with ``;`` (choices that depend on another key) is never read as choices.
    """
    if not isinstance(default, str) or "|" not in comment or ";" in comment:
        return None
    out = []
    for i, part in enumerate(comment.split("|")):
        words = [w.rstrip(":.,") for w in part.strip().split()]
        if not words:
            return None
        word = default if i == 0 and default in words else words[0]
        if not re.fullmatch(r"[A-Za-z_][A-Za-z0-9_]*", word):
            return None
        out.append(word)
    return tuple(out) if default in out else None


def _comments(path: Path) -> dict[str, str]:
    out = {}
    for line in path.read_text().splitlines():
        m = re.match(r"^([A-Za-z_][A-Za-z0-9_]*):[^#]*#\s?(.*)$", line)
        if m:
            out[m.group(1)] = m.group(2).strip()
    return out


def _type_of(name: str, default: Any) -> str:
    if name in _STR_LISTS:
        return "list[str]"
    if default is None:
        return NULLABLE.get(name, "any")
    if isinstance(default, bool):
        return "bool"
    if isinstance(default, int):
        return "int"
    if isinstance(default, float):
        return "float"
    if isinstance(default, str):
        return "str"
    if isinstance(default, list):
        if all(isinstance(v, str) for v in default) and default:
            return "list[str]"
        return "list[int]"
    return "any"


@dataclass
class ConfigSchema:
    """The typed keys of one recipe config (see the module docstring for where types and ranges come from)."""

    path: Path
    keys: dict[str, KeySpec] = field(default_factory=dict)

    @classmethod
    def from_yaml(cls, path: str | os.PathLike) -> ConfigSchema:
        path = Path(path)
        raw = OmegaConf.to_container(OmegaConf.load(path))
        comments = _comments(path)
        keys = {}
        for name, default in raw.items():
            type_ = _type_of(name, default)
            comment = comments.get(name, "")
            keys[name] = KeySpec(
                name,
                type_,
                default,
                nullable=default is None,
                choices=_choices(default, comment),
                comment=comment,
                **_range(name, type_),
            )
        return cls(path, keys)

    # -- parsing --------------------------------------------------------------------------------------------
    def _fail(self, name: str, raw: Any, expected: str, fix: str = "") -> ConfigError:
        fix = fix or f"e.g. {name}={self._example(name)}"
        return ConfigError(f"{name}: expected {expected}, got {name}={raw}. Fix: {fix}.")

    def _example(self, name: str) -> str:
        spec = self.keys[name]
        d = spec.default
        if isinstance(d, bool):
            return str(d).lower()
        if isinstance(d, list):
            return "[" + ",".join(str(v) for v in d) + "]"
        return "null" if d is None else str(d)

    def coerce(self, name: str, value: Any, raw: Any = None) -> Any:
        """Check one value against ``name``'s type and range; return it converted (``int`` -> ``float``)."""
        spec = self.keys[name]
        raw = value if raw is None else raw
        expected = spec.describe()
        if value is None:
            if spec.nullable or spec.type == "any":
                return None
            raise self._fail(name, raw, f"{expected} (not null)")
        t = spec.type
        if t == "any":
            return value
        if t == "bool":
            if isinstance(value, bool) and (not isinstance(raw, str) or raw.strip().lower() in ("true", "false")):
                return value
            raise self._fail(name, raw, "a boolean: true or false")
        if t == "int":
            if isinstance(value, bool) or not isinstance(value, int):
                raise self._fail(name, raw, f"an integer ({expected})")
            self._check_range(spec, value, raw)
            return value
        if t == "float":
            if isinstance(value, str):
                try:
                    value = float(value)
                except ValueError:
                    raise self._fail(name, raw, f"a number ({expected})") from None
            if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
                raise self._fail(name, raw, f"a finite number ({expected})")
            value = float(value)
            self._check_range(spec, value, raw)
            return value
        if t == "str":
            if not isinstance(value, str):
                value = str(value) if isinstance(value, (int, float)) and not isinstance(value, bool) else value
            if not isinstance(value, str):
                raise self._fail(name, raw, "a string")
            if spec.choices and value not in spec.choices:
                close = difflib.get_close_matches(value, spec.choices, n=1)
                hint = f"did you mean {name}={close[0]}" if close else f"one of {', '.join(spec.choices)}"
                raise self._fail(name, raw, f"one of {' | '.join(spec.choices)}", hint)
            return value
        if t in ("list[int]", "list[str]"):
            if not isinstance(value, list):
                raise self._fail(name, raw, f"a list ({t}), written like [64,64]")
            elem = int if t == "list[int]" else str
            for v in value:
                if isinstance(v, bool) or not isinstance(v, elem):
                    raise self._fail(name, raw, f"a list of {elem.__name__}s; {v!r} is a {type(v).__name__}")
                if elem is int and v < 1:
                    raise self._fail(name, raw, "a list of positive integers (sizes)")
            return list(value)
        return value

    @staticmethod
    def _check_range(spec: KeySpec, value: float, raw: Any) -> None:
        lo_bad = spec.low is not None and (value <= spec.low if spec.low_open else value < spec.low)
        hi_bad = spec.high is not None and (value >= spec.high if spec.high_open else value > spec.high)
        if lo_bad or hi_bad:
            raise ConfigError(
                f"{spec.name}: expected {spec.describe()}, got {spec.name}={raw} (out of range). "
                f"Fix: pass a value in range (default {spec.default})."
            )

    def parse_overrides(self, argv: Sequence[str]) -> dict[str, Any]:
        """``key=value`` overrides -> checked, converted values. Refuses malformed or unknown overrides."""
        out: dict[str, Any] = {}
        for arg in argv:
            if "=" not in arg:
                raise ConfigError(f"override {arg!r}: expected key=value (e.g. seed=1). See --help for the keys.")
            name, raw = arg.split("=", 1)
            name = name.strip()
            if name not in self.keys:
                close = difflib.get_close_matches(name, self.keys, n=3)
                hint = f" Did you mean {', '.join(close)}?" if close else ""
                known = ", ".join(sorted(self.keys))
                raise ConfigError(
                    f"unknown config key in overrides: {name!r} is not a key of {self.path}.{hint} Known keys: {known}."
                )
            try:
                value = yaml.safe_load(raw) if raw.strip() else ""
            except yaml.YAMLError as err:
                problem = str(err).splitlines()[0]
                raise self._fail(name, raw, f"{self.keys[name].describe()}; it does not parse ({problem})") from None
            if self.keys[name].type == "str" and value is not None and not isinstance(value, str):
                value = raw  # a run_name like 007 stays text
            out[name] = self.coerce(name, value, raw)
        return out

    def check(self, cfg: Any) -> None:
        """Check every key of a merged config (defaults included) against the schema."""
        for name in self.keys:
            if name in cfg:
                value = cfg[name]
                self.coerce(name, OmegaConf.to_object(value) if OmegaConf.is_config(value) else value)

    def help(self, prog: str) -> str:
        """Every key with its type, default and the comment from ``config.yaml``."""
        lines = [
            f"usage: python {prog} [key=value ...] [--debug] [--help]",
            "",
            f"Overrides of {self.path} (OmegaConf dot-list syntax; booleans are true/false, lists [64,64]).",
            "--debug shows the full traceback of an error.",
            "",
        ]
        width = max(len(n) for n in self.keys)
        for name, spec in self.keys.items():
            default = self._example(name)
            line = f"  {name:<{width}}  {spec.describe():<28} default {default}"
            if spec.comment:
                line += f"  # {spec.comment}"
            lines.append(line)
        return "\n".join(lines) + "\n"
