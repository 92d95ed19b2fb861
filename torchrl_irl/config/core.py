"""Typed recipe configs: dataclass groups, one schema derived from them, ``key=value`` overrides, YAML and ``--help``.

A recipe's configuration is a dataclass of groups (``env``, ``data``, ``collector``, ``policy``, ``reward_model``,
``eval``, ``run``, ...), each a dataclass of typed leaves declared with :func:`option`. Everything else is derived
from that one structure, so it cannot drift:

* :class:`Schema` walks it: each leaf's dotted path (``collector.total_frames``), its command-line name (the leaf's
  name unless an ``alias`` is given: ``reward_model.lr`` is ``discriminator_lr``), its type from the annotation
  (``int``, ``float``, ``bool``, ``str``, ``list[int]``, ``list[str]``, ``X | None``, ``Literal[...]`` choices) and its
  range (explicit, else by name: counts ``>= 1``, learning rates ``> 0``, discounts in ``(0, 1]``, ...).
* :meth:`Schema.parse` checks ``key=value`` overrides one by one on their raw text (the short name or the dotted
  path): booleans are only ``true``/``false``, ints refuse ``1.5`` but take ``1e5``, lists parse as lists of the
  element type, interpolations (``${...}``) are refused, and a key that was renamed is refused with its new name.
* :meth:`Schema.render_yaml` writes the recipe's ``config.yaml`` (grouped, each default its real value, each
  leaf's help as its comment) and :meth:`Schema.help` its ``--help``; a test checks every ``config.yaml`` equals
  its render.

This module imports only the standard library and PyYAML: ``--help`` and a bad override are answered before torch
loads.

Example:
    >>> from dataclasses import dataclass, field
    >>> from torchrl_irl.config import Schema, option
    >>> @dataclass
    ... class Optim:
    ...     lr: float = option(1e-3, "Adam step size")
    ...     num_steps: int = option(100, "gradient steps")
    >>> @dataclass
    ... class Config:
    ...     optim: Optim = field(default_factory=Optim)
    >>> cfg = Schema.of(Config).build(["lr=3e-4", "optim.num_steps=1e3"])
    >>> cfg.optim.lr, cfg.optim.num_steps
    (0.0003, 1000)
"""

from __future__ import annotations

import dataclasses
import difflib
import math
import re
import types
import typing
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any, Literal

import yaml

__all__ = ["ConfigError", "KeySpec", "Schema", "group", "option", "to_dict"]


class ConfigError(ValueError):
    """A recipe config or command-line override that cannot be used (names the key, value, expectation, fix)."""


_MISSING = dataclasses.MISSING


def option(
    default: Any,
    help: str = "",  # noqa: A002 - the word the reader expects
    *,
    alias: str | None = None,
    low: float | None = None,
    high: float | None = None,
    low_open: bool = False,
    high_open: bool = False,
) -> Any:
    """One typed leaf of a config group: its real default, a one-line help, and optionally a range or alias.

    Args:
        default: the default value (lists are copied per instance).
        help: the one-line description shown in ``--help`` and as the ``config.yaml`` comment.

    Keyword Args:
        alias: the command-line / flat name when it differs from the field name (unique within a recipe).
        low, high, low_open, high_open: the accepted range; ``None`` falls back to the rule by name.
    """
    metadata = {"help": help, "alias": alias, "low": low, "high": high, "low_open": low_open, "high_open": high_open}
    if isinstance(default, list):
        return dataclasses.field(default_factory=lambda d=tuple(default): list(d), metadata=metadata)
    return dataclasses.field(default=default, metadata=metadata)


def group(cls: type, **defaults: Any) -> Any:
    """A group field whose defaults differ from the group's own (``collector: CollectorConfig = group(...)``)."""
    names = {f.name for f in dataclasses.fields(cls)}
    unknown = sorted(set(defaults) - names)
    if unknown:
        raise TypeError(f"group({cls.__name__}, ...): {unknown} are not fields of {cls.__name__}")

    def make() -> Any:  # lists are copied per instance, as option() does
        return cls(**{k: list(v) if isinstance(v, list) else v for k, v in defaults.items()})

    return dataclasses.field(default_factory=make)


# -- ranges by name, where a leaf states none ---------------------------------------------------------------------
_INT_AT_LEAST_1 = re.compile(
    r"^(num_(?!steps_initial$).*|total_frames|num_steps|frames_per_.*|.*_interval|.*batch_size|.*_epochs|"
    r".*_episodes|.*_iters|subsample_every|horizon|grid_size|buffer_size|max_episode_steps|stop_patience|"
    r"iterations|.*_iterations|workers|envs|demos|episodes|interval|steps|epochs|updates|every|.*_every|patience|"
    r"capacity|samples_per_condition|conditions)$"
)
_FLOAT_POSITIVE = re.compile(
    r"^(lr|(?!dual_lr$).*_lr|max_kl|clip_epsilon|damping|tau|noise_std|goal_radius|utd_ratio|temperature|.*_std)$"
)
_FLOAT_NONNEG = re.compile(
    r"^(dual_lr|.*_coeff|.*_weight|weight_decay|reward_l2|l2_coeff|agreement_tol|epsilon|wind|action_bound_eps|"
    r"cg_residual_tol|max_grad_norm|.*_max_grad_norm|clip|reward_clip)$"
)
_UNIT_OPEN_CLOSED = re.compile(r"^(gamma|gae_lambda|discount)$")  # (0, 1]
_UNIT_CLOSED = re.compile(r"^(beta|beta_start|beta_end|backtrack_coeff)$")  # [0, 1]
_UNIT_OPEN = re.compile(r"^(val_fraction)$")  # (0, 1)


def _range_by_name(name: str, type_: str) -> dict[str, Any]:
    if type_ == "int":
        return {"low": 1} if _INT_AT_LEAST_1.match(name) else {"low": 0}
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
    return {}


@dataclass(frozen=True)
class KeySpec:
    """One leaf of a recipe config."""

    path: str  # dotted path in the structure: "collector.total_frames"
    name: str  # command-line name: "total_frames"
    type: str  # int | float | bool | str | list[int] | list[str]
    default: Any
    nullable: bool = False
    choices: tuple[str, ...] | None = None
    help: str = ""
    low: float | None = None
    high: float | None = None
    low_open: bool = False
    high_open: bool = False

    def describe(self) -> str:
        t = " | ".join(self.choices) if self.choices else self.type
        if self.nullable:
            t += " | null"
        if self.low is not None or self.high is not None:
            lo = "(-inf" if self.low is None else f"{'(' if self.low_open else '['}{self.low:g}"
            hi = "inf)" if self.high is None else f"{self.high:g}{')' if self.high_open else ']'}"
            t += f", in {lo}, {hi}"
        return t

    def example(self) -> str:
        return _text(self.default)


def _text(value: Any) -> str:
    if isinstance(value, bool):
        return str(value).lower()
    if value is None:
        return "null"
    if isinstance(value, list):
        return "[" + ",".join(_text(v) for v in value) + "]"
    return str(value)


def _leaf_type(hint: Any, where: str) -> tuple[str, bool, tuple[str, ...] | None]:
    """(type, nullable, choices) of a leaf annotation."""
    nullable = False
    origin = typing.get_origin(hint)
    if origin in (typing.Union, types.UnionType):
        args = [a for a in typing.get_args(hint) if a is not type(None)]
        nullable = len(args) < len(typing.get_args(hint))
        if len(args) != 1:
            raise TypeError(f"{where}: a leaf is one type or that type | None, got {hint}")
        hint = args[0]
        origin = typing.get_origin(hint)
    if origin is Literal:
        choices = tuple(typing.get_args(hint))
        if not all(isinstance(c, str) for c in choices):
            raise TypeError(f"{where}: Literal choices must be strings, got {choices}")
        return "str", nullable, choices
    if origin is list:
        (elem,) = typing.get_args(hint)
        if elem not in (int, str, float):
            raise TypeError(f"{where}: lists of int, float or str only, got {hint}")
        return f"list[{elem.__name__}]", nullable, None
    if hint in (int, float, bool, str):
        return hint.__name__, nullable, None
    raise TypeError(f"{where}: unsupported leaf type {hint}")


class Schema:
    """The typed leaves of one recipe config class (see the module docstring).

    Args:
        config_cls: the recipe's config dataclass (groups of :func:`option` leaves).

    Keyword Args:
        renamed: old command-line names refused with their new name (``{"iterations": "num_iterations"}``);
            merged over :data:`RENAMED`.
        derived: ``{command-line name: rule}`` of the keys whose default the env decides when they are not given
            (:mod:`torchrl_irl.config.env_defaults`); ``--help`` shows the rule beside the declared default.
    """

    def __init__(
        self, config_cls: type, *, renamed: Mapping[str, str] | None = None, derived: Mapping[str, str] | None = None
    ) -> None:
        if not dataclasses.is_dataclass(config_cls):
            raise TypeError(f"Schema: expected a dataclass, got {config_cls!r}")
        self.config_cls = config_cls
        self.keys: dict[str, KeySpec] = {}  # by command-line name
        self.paths: dict[str, KeySpec] = {}  # by dotted path
        self.groups: dict[str, type] = {}  # dotted group path -> its dataclass
        self.group_help: dict[str, str] = {}
        self._walk(config_cls, "")
        self.renamed = {**RENAMED, **(renamed or {})}
        self.renamed = {old: new for old, new in self.renamed.items() if old not in self.keys}
        unknown = sorted(set(derived or {}) - set(self.keys))
        if unknown:
            raise TypeError(f"{config_cls.__name__}: derived keys {unknown} are not keys of this config")
        self.derived: dict[str, str] = dict(derived or {})

    @classmethod
    def of(cls, config_cls: type, **kwargs: Any) -> Schema:
        return cls(config_cls, **kwargs)

    def _walk(self, cls: type, prefix: str) -> None:
        hints = typing.get_type_hints(cls)
        for f in dataclasses.fields(cls):
            path = f"{prefix}{f.name}"
            hint = hints[f.name]
            if dataclasses.is_dataclass(hint):
                self.groups[path] = hint
                self.group_help[path] = (hint.__doc__ or "").strip().splitlines()[0] if hint.__doc__ else ""
                self._walk(hint, f"{path}.")
                continue
            type_, nullable, choices = _leaf_type(hint, f"{cls.__name__}.{f.name}")
            meta = f.metadata
            name = meta.get("alias") or f.name
            default = f.default if f.default is not _MISSING else f.default_factory()  # type: ignore[misc]
            rng = {k: meta.get(k) for k in ("low", "high")}
            if rng["low"] is None and rng["high"] is None:
                rng = _range_by_name(f.name, type_)
            else:
                rng = {**rng, "low_open": meta.get("low_open", False), "high_open": meta.get("high_open", False)}
            spec = KeySpec(path, name, type_, default, nullable, choices, meta.get("help", ""), **rng)
            if name in self.keys:
                raise TypeError(
                    f"{self.config_cls.__name__}: {path} and {self.keys[name].path} share the command-line name "
                    f"{name!r}: give one an alias"
                )
            if name in self.groups and not path.startswith(f"{name}."):  # env=... is the env group's id: allowed
                raise TypeError(f"{self.config_cls.__name__}: the leaf name {name!r} is also a group")
            self.keys[name] = spec
            self.paths[path] = spec

    # -- checking ---------------------------------------------------------------------------------------------------
    def _fail(self, spec: KeySpec, raw: Any, expected: str, fix: str = "") -> ConfigError:
        fix = fix or f"e.g. {spec.name}={spec.example()}"
        return ConfigError(f"{spec.name}: expected {expected}, got {spec.name}={raw}. Fix: {fix}.")

    def coerce(self, spec: KeySpec, value: Any, raw: Any = None) -> Any:
        """Check one value against a leaf's type and range; return it converted (``1e5`` -> ``100000``)."""
        raw = _text(value) if raw is None else raw
        if value is None:
            if spec.nullable:
                return None
            raise self._fail(spec, raw, f"{spec.describe()} (not null)")
        t = spec.type
        if t == "bool":
            if isinstance(value, bool) and (not isinstance(raw, str) or raw.strip().lower() in ("true", "false")):
                return value
            raise self._fail(spec, raw, "a boolean: true or false")
        if t == "int":
            if isinstance(value, str):
                try:
                    value = float(value)  # YAML reads 1e5 as text
                except ValueError:
                    raise self._fail(spec, raw, f"an integer ({spec.describe()})") from None
            if isinstance(value, float) and math.isfinite(value) and value.is_integer():
                value = int(value)  # 1e5, 2048.0: integral floats are integers
            if isinstance(value, bool) or not isinstance(value, int):
                raise self._fail(spec, raw, f"an integer ({spec.describe()})")
            self._check_range(spec, value, raw)
            return value
        if t == "float":
            if isinstance(value, str):
                try:
                    value = float(value)
                except ValueError:
                    raise self._fail(spec, raw, f"a number ({spec.describe()})") from None
            if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
                raise self._fail(spec, raw, f"a finite number ({spec.describe()})")
            value = float(value)
            self._check_range(spec, value, raw)
            return value
        if t == "str":
            if isinstance(value, (int, float)) and not isinstance(value, bool):
                value = str(raw) if isinstance(raw, str) else str(value)
            if not isinstance(value, str):
                raise self._fail(spec, raw, "a string")
            if spec.choices and value not in spec.choices:
                close = difflib.get_close_matches(value, spec.choices, n=1)
                hint = f"did you mean {spec.name}={close[0]}" if close else f"one of {', '.join(spec.choices)}"
                raise self._fail(spec, raw, f"one of {' | '.join(spec.choices)}", hint)
            return value
        # lists
        if not isinstance(value, (list, tuple)):
            raise self._fail(spec, raw, f"a list ({t}), written like [64,64]")
        elem = {"list[int]": int, "list[str]": str, "list[float]": float}[t]
        out = []
        for v in value:
            if elem is float and isinstance(v, int) and not isinstance(v, bool):
                v = float(v)
            if isinstance(v, bool) or not isinstance(v, elem):
                raise self._fail(spec, raw, f"a list of {elem.__name__}s; {v!r} is a {type(v).__name__}")
            if elem is int and v < 1:
                raise self._fail(spec, raw, "a list of positive integers (sizes)")
            out.append(v)
        return out

    @staticmethod
    def _check_range(spec: KeySpec, value: float, raw: Any) -> None:
        lo_bad = spec.low is not None and (value <= spec.low if spec.low_open else value < spec.low)
        hi_bad = spec.high is not None and (value >= spec.high if spec.high_open else value > spec.high)
        if lo_bad or hi_bad:
            raise ConfigError(
                f"{spec.name}: expected {spec.describe()}, got {spec.name}={raw} (out of range). "
                f"Fix: pass a value in range (default {spec.example()})."
            )

    def lookup(self, key: str) -> KeySpec:
        """The leaf a command-line key names (short name or dotted path); refuses unknown and renamed keys."""
        if key in self.keys:
            return self.keys[key]
        if key in self.paths:
            return self.paths[key]
        if key in self.renamed:
            new = self.renamed[key]
            raise ConfigError(f"{key}: this key is now called {new}. Fix: {new}=... (same meaning).")
        if key in self.groups:
            leaves = ", ".join(s.name for s in self.paths.values() if s.path.startswith(key + "."))
            raise ConfigError(f"{key}: is a group, not a key. Set one of its keys: {leaves}.")
        close = difflib.get_close_matches(key, [*self.keys, *self.paths], n=3)
        hint = f" Did you mean {', '.join(close)}?" if close else ""
        raise ConfigError(
            f"unknown config key in overrides: {key!r} is not a key of {self.config_cls.__name__}.{hint} "
            "See --help for the keys."
        )

    def parse(self, argv: Sequence[str]) -> dict[str, Any]:
        """``key=value`` overrides -> ``{dotted path: checked value}``. Refuses malformed, unknown or renamed keys."""
        out: dict[str, Any] = {}
        for arg in argv:
            if "=" not in arg:
                raise ConfigError(f"override {arg!r}: expected key=value (e.g. seed=1). See --help for the keys.")
            key, raw = arg.split("=", 1)
            spec = self.lookup(key.strip())
            if "${" in raw:
                raise ConfigError(
                    f"{spec.name}: interpolation is off in command-line overrides, got {spec.name}={raw}. "
                    "Fix: type the value itself (the shell can expand variables before the recipe sees them)."
                )
            try:
                value = yaml.safe_load(raw) if raw.strip() else ""
            except yaml.YAMLError as err:
                problem = str(err).splitlines()[0]
                raise self._fail(spec, raw, f"{spec.describe()}; it does not parse ({problem})") from None
            if spec.type == "str" and value is not None and not isinstance(value, str):
                value = raw  # a run_name like 007 stays text
            if spec.path in out:
                raise ConfigError(f"{spec.name}: given twice in the overrides. Fix: pass it once.")
            out[spec.path] = self.coerce(spec, value, raw)
        return out

    def build(self, argv: Sequence[str] = ()) -> Any:
        """The config instance: defaults with ``argv``'s overrides applied, every leaf checked."""
        return self.from_flat(self.parse(argv))

    def from_flat(self, values: Mapping[str, Any]) -> Any:
        """An instance from ``{dotted path: value}`` (missing leaves keep their defaults), every leaf checked."""
        unknown = sorted(set(values) - set(self.paths))
        if unknown:
            raise ConfigError(f"{self.config_cls.__name__}: unknown keys {unknown}")

        instance = self.config_cls()  # defaults, with the recipe's group(...) defaults
        flat = {**self.flatten(instance), **values}
        flat = {path: self.coerce(self.paths[path], value) for path, value in flat.items()}
        self._check_key_lists(flat)
        self._assign(instance, flat)
        return instance

    def _check_key_lists(self, flat: Mapping[str, Any]) -> None:
        """``resume_override`` names keys of this config (an unknown one would be accepted silently)."""
        for path, value in flat.items():
            if path.rsplit(".", 1)[-1] != "resume_override":
                continue
            unknown = [k for k in value if k not in self.keys and k not in self.paths]
            if unknown:
                close = {k: difflib.get_close_matches(k, list(self.keys), n=1) for k in unknown}
                hint = "; ".join(f"{k}: did you mean {c[0]}?" for k, c in close.items() if c)
                raise ConfigError(
                    f"resume_override: {unknown} are not keys of this recipe{'; ' + hint if hint else ''}. "
                    "Fix: name keys as --help lists them."
                )

    def _assign(self, instance: Any, flat: Mapping[str, Any]) -> None:
        for path, value in flat.items():
            self.set(instance, path, value)

    def set(self, instance: Any, path: str, value: Any) -> None:
        """Set one leaf (dotted path) of an instance, checked against its type and range."""
        *parents, leaf = path.split(".")
        obj = instance
        for p in parents:
            obj = getattr(obj, p)
        object.__setattr__(obj, leaf, self.coerce(self.paths[path], value))

    def flatten(self, instance: Any) -> dict[str, Any]:
        """``{dotted path: value}`` of every leaf of an instance."""
        out = {}
        for path in self.paths:
            obj = instance
            for part in path.split("."):
                obj = getattr(obj, part)
            out[path] = list(obj) if isinstance(obj, list) else obj
        return out

    def by_name(self, instance: Any) -> dict[str, Any]:
        """``{command-line name: value}`` of every leaf (the flat view checkpoints and summaries compare)."""
        flat = self.flatten(instance)
        return {spec.name: flat[spec.path] for spec in self.paths.values()}

    # -- rendering --------------------------------------------------------------------------------------------------
    def render_yaml(self, header: str = "") -> str:
        """The recipe's ``config.yaml``: grouped, every default its real value, each leaf's help as its comment."""
        lines = [f"# {line}".rstrip() for line in header.strip().splitlines()] if header.strip() else []
        lines.append("# Generated from the recipe's config dataclass; edit that, then: python -m torchrl_irl.config")
        self._render(self.config_cls, "", 0, lines)
        return "\n".join(lines) + "\n"

    def _render(self, cls: type, prefix: str, depth: int, lines: list[str]) -> None:
        pad = "  " * depth
        instance_defaults = self.flatten(self.config_cls())
        for f in dataclasses.fields(cls):
            path = f"{prefix}{f.name}"
            if path in self.groups:
                doc = self.group_help.get(path, "")
                lines.append(f"{pad}{f.name}:" + (f"  # {doc}" if doc else ""))
                self._render(self.groups[path], f"{path}.", depth + 1, lines)
                continue
            spec = self.paths[path]
            value = _text(instance_defaults[path])
            if spec.type == "str" and instance_defaults[path] is not None:
                value = yaml.safe_dump(instance_defaults[path], default_style=None).strip().removesuffix("\n...")
            comment = spec.help
            if spec.name != f.name:
                comment = f"[{spec.name}] {comment}".strip()
            lines.append(f"{pad}{f.name}: {value}" + (f"  # {comment}" if comment else ""))

    def help(self, prog: str, description: str = "") -> str:
        """``--help``: every key by group, with its type, default and help."""
        lines = [f"usage: {prog} [key=value ...] [--debug] [--help]", ""]
        if description:
            lines += [description.strip(), ""]
        lines += [
            "Keys are given by name (total_frames=...) or by path (collector.total_frames=...); booleans are",
            "true/false, lists [64,64], null for none. --debug shows the full traceback of an error.",
        ]
        if self.derived:
            lines += [
                "Keys marked env-derived take their default from the env (the value shown is Pendulum-v1's); the run",
                "logs each one's value and why at start (torchrl_irl.config.env_defaults).",
            ]
        defaults = self.flatten(self.config_cls())
        width = max(len(s.name) for s in self.paths.values())
        current = None
        for spec in self.paths.values():
            grp = spec.path.rsplit(".", 1)[0] if "." in spec.path else ""
            if grp != current:
                current = grp
                doc = self.group_help.get(grp, "")
                lines += ["", f"{grp or 'top level'}:" + (f"  {doc}" if doc else "")]
            line = f"  {spec.name:<{width}}  {spec.describe():<30} default {_text(defaults[spec.path])}"
            if spec.help:
                line += f"  # {spec.help}"
            lines.append(line)
            if spec.name in self.derived:
                lines.append(f"  {'':<{width}}  ({self.derived[spec.name]}; given on the command line: kept)")
        return "\n".join(lines) + "\n"


def to_dict(instance: Any) -> dict[str, Any]:
    """A config instance as nested plain dicts (for ``config.yaml`` in the run directory and manifests)."""
    return dataclasses.asdict(instance)


#: Old command-line names that one concept's single name replaced; refused with the new name (every recipe).
RENAMED: dict[str, str] = {
    "iterations": "num_iterations",
    "val_episodes": "eval_episodes",
    "policy_collector": "collector",
    "rollout_collector": "collector",
}
