"""Env-aware defaults: one probe of the task, one rule table, applied to every recipe's config the same way.

A recipe's defaults are tuned on Pendulum-v1 (200-step episodes, 3 observations, 1 action, no terminations). On
another task some of them must follow the task: the budget (a dm-control task's 1000-step episodes), the
evaluation and checkpoint intervals, on shorter episodes the batch (as many episodes per batch) and the
discriminator's steps per batch, whether the learned reward prices terminations with an absorbing state, the
collector that can step the env. This module decides those from an :class:`EnvProfile` in two steps:

1. :func:`profile_env` probes the env cheaply and deterministically, before training and before torch loads: its
   family (``gymnasium-classic``, ``gymnasium-mujoco``, ``gymnasium``, ``dm_control``), its horizon (the
   registered time limit; dm-control's 1000-step episodes), its observation and action sizes, discrete or
   continuous actions, and whether episodes can terminate: from the env itself (MuJoCo's
   ``terminate_when_unhealthy``) or a seeded random probe of :data:`PROBE_STEPS` steps (seed 0, whatever the run's
   seed, so every seed of a task gets the same settings).
2. :data:`RULES` maps the profile to a value for each *derived* key; :data:`RECIPE_RULES` says which keys of which
   recipe are derived, by which rule. A key the user sets on the command line is never derived (every key stays
   overridable). A recipe's declared defaults are tuned on its declared env (Pendulum-v1 for most): the rules
   scale from that env's profile, so on it every rule gives the declared default.

:func:`apply_env_defaults` (called by :func:`torchrl_irl.config.load`) sets the derived values and logs one line
per key saying what it chose and why; :func:`check_env_support` refuses what a recipe cannot do on the env (with
the alternative named) and runs in the recipes' fast pre-check (:func:`torchrl_irl.cli.preflight`) as well as in
``load``: the env ids a recipe is written for (:data:`ENVS_ONLY`, checked by id before any env is made) and what it
cannot do on an env's profile (:data:`LIMITS`); :func:`check_learner_support` refuses, in the same places, a changed
key of the off-policy learner the env's actions do not train (SAC's on discrete actions, soft Q-learning's on
continuous ones). ``--help`` shows each derived key's rule.

Example:
    >>> from torchrl_irl.config.env_defaults import profile_env, budget_factor
    >>> p = profile_env("InvertedPendulum-v5")
    >>> p.family, p.horizon, p.terminates, budget_factor(p)
    ('gymnasium-mujoco', 1000, True, 5.0)
"""

from __future__ import annotations

import dataclasses
import logging
import math
import sys
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from torchrl_irl.config.core import ConfigError
from torchrl_irl.config.env_profile import (  # re-exported: the profile is part of this module's interface
    PROBE_STEPS,
    REFERENCE,
    EnvProfile,
    profile_env,
)
from torchrl_irl.config.offpolicy import SACConfig, check_learner_keys
from torchrl_irl.expert_roots import metadata_demo_episodes  # torch-free, as the pre-check needs

logger = logging.getLogger(__name__)

__all__ = [
    "PROBE_STEPS",
    "RECIPE_RULES",
    "REFERENCE",
    "RULES",
    "ENVS_ONLY",
    "LIMITS",
    "EnvProfile",
    "EnvsOnly",
    "Limit",
    "Rule",
    "apply_env_defaults",
    "budget_factor",
    "check_env_id_support",
    "check_env_override",
    "check_env_support",
    "check_learner_support",
    "derived_keys",
    "profile_env",
    "recipe_name",
]


# -- the rules ------------------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class Rule:
    """One way to derive a key: ``derive(profile, base, declared default, config values by name)`` returns
    ``(value, why)``, where ``base`` is the profile of the env the declared default is tuned on (the recipe's
    declared env); ``text`` is what ``--help`` shows."""

    text: str
    derive: Callable[[EnvProfile, EnvProfile, Any, Mapping[str, Any]], tuple[Any, str]]


def budget_factor(profile: EnvProfile) -> float:
    """``(H / 200) · sqrt(action size)``: the reference's budget buys the same number of episodes, and a wider
    action takes more of them (1 on Pendulum-v1; no time limit counts as H = 200)."""
    horizon = profile.horizon or REFERENCE.horizon
    return (horizon / REFERENCE.horizon) * math.sqrt(max(profile.action_dim, 1))


def _whole_batches(value: float, values: Mapping[str, Any]) -> int:
    batch = values.get("frames_per_batch")
    if isinstance(batch, int) and batch > 0:
        return int(math.ceil(value / batch - 1e-9) * batch)
    return int(math.ceil(value - 1e-9))


def _scaled(profile: EnvProfile, base: EnvProfile, default: Any, values: Mapping[str, Any]) -> tuple[Any, str]:
    factor = budget_factor(profile) / budget_factor(base)
    if default is None or factor == 1:
        return default, f"the declared default (tuned on {base.env_id}; factor 1 here)"
    value = _whole_batches(default * factor, values)
    h, hb = profile.horizon or REFERENCE.horizon, base.horizon or REFERENCE.horizon
    return value, (
        f"{default} × {factor:.3g} (horizon {h}/{hb} × sqrt({profile.action_dim}/{base.action_dim} action dims) "
        f"from {base.env_id}, where the default is tuned), whole batches"
    )


#: The longest effective horizon ``1 / (1 - gamma)`` the discount rule gives (gamma 0.99).
MAX_EFFECTIVE_HORIZON = 100


def _discount(profile: EnvProfile, base: EnvProfile, default: Any, values: Mapping[str, Any]) -> tuple[Any, str]:
    h, hb = profile.horizon or REFERENCE.horizon, base.horizon or REFERENCE.horizon
    if not isinstance(default, float) or not 0 < default < 1:
        return default, "the declared default"
    declared = 1.0 / (1.0 - default)
    effective = min(max(declared * h / hb, declared), max(MAX_EFFECTIVE_HORIZON, declared))
    if effective == declared:
        return default, f"the declared default (effective horizon 1/(1-gamma) = {declared:.3g} steps, kept here)"
    value = round(1.0 - 1.0 / effective, 6)
    return value, (
        f"effective horizon 1/(1-gamma) {declared:.3g} × {h}/{hb} (horizon from {base.env_id}, where {default} is "
        f"tuned) = {effective:.3g} steps"
        + (f", capped at {MAX_EFFECTIVE_HORIZON}" if effective < declared * h / hb else "")
    )


def _trajectory_discount(
    profile: EnvProfile, base: EnvProfile, default: Any, values: Mapping[str, Any]
) -> tuple[Any, str]:
    value, why = _discount(profile, base, default, values)
    h = profile.horizon
    if not profile.terminates or not h or not isinstance(value, float):
        return value, why
    whole = round(1.0 - 1.0 / h, 6)
    if whole <= value:
        return value, why
    return whole, (
        f"effective horizon 1/(1-gamma) = H = {h} steps: the env can terminate ({profile.termination_evidence}), "
        f"and the cost is fitted on whole {h}-step trajectories (absorbing steps after a termination counted "
        f"undiscounted), so the sampler's return must weigh an early termination as the cost does (the horizon "
        f"rule alone would give {value}: {why})"
    )


def _demo_batch(profile: EnvProfile, base: EnvProfile, default: Any, values: Mapping[str, Any]) -> tuple[Any, str]:
    n, h, k = values.get("num_demos"), profile.horizon, values.get("subsample_every", 1)
    if not isinstance(default, int) or not isinstance(n, int) or not isinstance(k, int) or k < 1 or not h:
        return default, "the declared default"
    held = n * math.ceil(h / k)
    kept = f"{n} demo episode{'s' if n != 1 else ''} of up to {h} steps" + (f", every {k}th kept," if k > 1 else "")
    if held >= default:
        return default, f"the declared default ({kept} hold up to {held} transitions)"
    return held, (
        f"{kept} hold {held} transitions, fewer than the declared {default}: the whole demo set per step "
        "(more demos: num_demos=)"
    )


def _batch(profile: EnvProfile, base: EnvProfile, default: Any, values: Mapping[str, Any]) -> tuple[Any, str]:
    h, hb = profile.horizon or REFERENCE.horizon, base.horizon or REFERENCE.horizon
    envs = values.get("num_envs")
    if not isinstance(default, int) or not isinstance(envs, int) or envs < 1 or h >= hb:
        return default, f"the declared default (horizon {h}, not shorter than {base.env_id}'s {hb})"
    value = max(envs, round(default * h / hb / envs) * envs)
    return value, (
        f"{default} × {h}/{hb} (horizon from {base.env_id}, where the default is tuned): a batch holds as many "
        f"episodes ({default / hb:.3g}), so the policy and the discriminator update as often per episode; a "
        f"multiple of num_envs={envs}"
    )


def _discriminator_steps(
    profile: EnvProfile, base: EnvProfile, default: Any, values: Mapping[str, Any]
) -> tuple[Any, str]:
    h, hb = profile.horizon or REFERENCE.horizon, base.horizon or REFERENCE.horizon
    if not isinstance(default, int) or h >= hb:
        return default, f"the declared default (horizon {h}, not shorter than {base.env_id}'s {hb})"
    value = max(default, round(default * hb / h))
    return value, (
        f"{default} × {hb}/{h} (horizon from {base.env_id}, where the default is tuned): the batch and the demos "
        f"hold {h}/{hb} the transitions per episode; measured, not derived: on Reacher-v5's 50-step episodes 4 and "
        "8 steps left GAIL's discriminator near chance, 16 did not (docs/howto/own-env.md)"
    )


def _demo_count(profile: EnvProfile, base: EnvProfile, default: Any, values: Mapping[str, Any]) -> tuple[Any, str]:
    h, hb = profile.horizon or REFERENCE.horizon, base.horizon or REFERENCE.horizon
    if not isinstance(default, int) or h >= hb:
        return default, f"the declared default (horizon {h}, not shorter than {base.env_id}'s {hb})"
    if values.get("demo_path"):
        return default, "the declared default (your own demos, demo_path=: their count is yours to choose)"
    want = max(default, round(default * hb / h))
    held = metadata_demo_episodes(profile.env_id, values.get("demo_root"))
    if held is None:
        return default, f"the declared default (no expert metadata for {profile.env_id} records its demo count)"
    value = max(default, min(want, held))  # never below the declared count (a set smaller than it is refused)
    return value, (
        f"{default} × {hb}/{h} = {want} (as many demo transitions as {default} of {base.env_id}'s {hb}-step "
        f"episodes, where the default is tuned)"
        + (f", capped at the {held} episodes of the demo set" if want > held else "")
    )


def _round(profile: EnvProfile, base: EnvProfile, default: Any, values: Mapping[str, Any]) -> tuple[Any, str]:
    h, hb = profile.horizon or REFERENCE.horizon, base.horizon or REFERENCE.horizon
    if not isinstance(default, int) or h <= hb:
        return default, f"the declared default (horizon {h}, not longer than {base.env_id}'s {hb})"
    value = round(default * h / hb)
    return value, (
        f"{default} × {h}/{hb} (horizon from {base.env_id}, where the default is tuned): a round samples as many "
        f"episodes ({default / hb:.3g}) for the expert to label; measured: on dm_control/finger-spin 1000 steps a "
        "round (one episode) left DAgger at 0.70 of the expert after 6 rounds (docs/howto/own-env.md)"
    )


def _absorbing(profile: EnvProfile, base: EnvProfile, default: Any, values: Mapping[str, Any]) -> tuple[Any, str]:
    if profile.terminates:
        return True, f"the env can terminate ({profile.termination_evidence}): absorbing state after terminations"
    return False, f"the env never terminates ({profile.termination_evidence})"


def _collector(profile: EnvProfile, base: EnvProfile, default: Any, values: Mapping[str, Any]) -> tuple[Any, str]:
    if default != "auto":
        return default, "as declared"
    if profile.family.startswith("gymnasium"):
        return "auto", f"{profile.family}: auto collects with the lean gymnasium collector (fastest, exact resume)"
    return "auto", f"{profile.family}: auto collects with TorchRL's Collector (the lean one steps gymnasium envs only)"


#: Rule name -> rule. Add a rule here, then name it for a recipe's key in :data:`RECIPE_RULES`.
RULES: dict[str, Rule] = {
    "budget": Rule(
        "env-derived: the default × (H / H_0) × sqrt(A / A_0), whole batches; H, A: the env's horizon and action "
        "dims, H_0, A_0: the declared env's",
        _scaled,
    ),
    "discount": Rule(
        "env-derived: the effective horizon 1/(1-gamma) grows with the episode, the declared one × H / H_0, never "
        f"below the declared gamma, at most {MAX_EFFECTIVE_HORIZON} steps (0.99)",
        _discount,
    ),
    "trajectory_discount": Rule(
        "env-derived: as the discount rule (1/(1-gamma) × H / H_0, at most 100 steps); on an env that can "
        "terminate, 1/(1-gamma) is the horizon H itself (the cost is fitted on undiscounted H-step trajectories, "
        "absorbing steps included: a shorter one makes a distant termination nearly free to the sampler)",
        _trajectory_discount,
    ),
    "demo_batch": Rule(
        "env-derived: the declared default, or num_demos × H where the demos hold fewer transitions (H: the "
        "env's horizon)",
        _demo_batch,
    ),
    "batch": Rule(
        "env-derived: on a shorter episode than the declared env's, the default × H / H_0 (as many episodes per "
        "batch), a multiple of num_envs; the declared default otherwise",
        _batch,
    ),
    "discriminator_steps": Rule(
        "env-derived: on a shorter episode than the declared env's, the default × H_0 / H (a measured rule); the "
        "declared default otherwise",
        _discriminator_steps,
    ),
    "demo_count": Rule(
        "env-derived: on a shorter episode than the declared env's, the default × H_0 / H (as many demo "
        "transitions), capped at the episodes the expert's demo set holds; the declared default otherwise",
        _demo_count,
    ),
    "round": Rule(
        "env-derived: on a longer episode than the declared env's, the default × H / H_0 (as many episodes per "
        "round for the expert to label); the declared default otherwise",
        _round,
    ),
    "absorbing": Rule("env-derived: true when the env can terminate (its spec or a seeded 300-step probe)", _absorbing),
    "collector": Rule("env-derived: auto is lean for gymnasium ids, torchrl for dm-control", _collector),
}

_ON_POLICY = {
    "total_frames": "budget",
    "eval_interval": "budget",
    "checkpoint_interval": "budget",
    "collector": "collector",
    "gamma": "discount",
}
_ADVERSARIAL = {"frames_per_batch": "batch", **_ON_POLICY, "num_discriminator_updates": "discriminator_steps"}
#: Recipe (its directory under ``recipes/``) -> {command-line key: rule name}.
RECIPE_RULES: dict[str, dict[str, str]] = {
    # frames_per_batch first: the budget keys are whole batches of the derived batch
    # num_demos before discriminator_batch_size: the demo batch is read from the derived count
    "gail": {
        **_ADVERSARIAL,
        "absorbing_state": "absorbing",
        "num_demos": "demo_count",
        "discriminator_batch_size": "demo_batch",
    },
    "airl": {
        **_ADVERSARIAL,
        "absorbing_state": "absorbing",
        "num_demos": "demo_count",
        "discriminator_batch_size": "demo_batch",
    },
    "gcl": {**_ON_POLICY, "gamma": "trajectory_discount", "absorbing_state": "absorbing"},
    "trpo": dict(_ON_POLICY),
    "reward_transfer": dict(_ON_POLICY),
    "expert": {"total_frames": "budget", "eval_interval": "budget", "checkpoint_interval": "budget"},
    "dac": {
        "total_frames": "budget",
        "eval_interval": "budget",
        "checkpoint_interval": "budget",
        "collector": "collector",
        "discriminator_batch_size": "demo_batch",
    },
    "sqil": {"collector": "collector"},
    "dagger": {"frames_per_round": "round"},
    "iq_learn": {"batch_size": "demo_batch"},
    # gcl_ilqr's allow_variable_horizon completes a terminated trajectory with absorbing steps of learned cost
    "gcl_ilqr": {"allow_variable_horizon": "absorbing"},
}

# -- what a recipe cannot do on an env -------------------------------------------------------------------------
#: Envs with a differentiable model and a task cost for ``recipes/gps`` (= ``torchrl_irl.control.tasks.TASKS``,
#: which imports torch; ``tests/recipes/test_families.py`` keeps the two equal).
GPS_ENVS = ("Pendulum-v1", "InvertedPendulum-v5", "Reacher-v5")
#: Envs with a dynamics source for ``recipes/gcl_ilqr``'s iLQR sampler (= ``torchrl_irl.trainers.gcl_ilqr.ILQR_ENVS``).
ILQR_ENVS = ("Pendulum-v1", "InvertedPendulum-v5")
#: ``recipes/maxent``'s tabular worlds (= the choices of ``GridWorldConfig.id``).
TABULAR_WORLDS = ("objectworld", "gridworld", "binaryworld")
#: The library's command-conditioned task (= ``torchrl_irl.conditional.env.POINT_MASS_ENV_ID``).
POINT_MASS = "PointMassNav-v0"


@dataclass(frozen=True)
class EnvsOnly:
    """A recipe that runs on the listed env ids only: refused by id, before any env is made."""

    env_ids: tuple[str, ...]
    why: str  # completes "<recipe> ..."
    fix: str


@dataclass(frozen=True)
class Limit:
    """Something a recipe cannot do on an env: ``found(profile, config values by name)`` says what of the env it is
    (``None``: not on this env); ``short`` is the support table's cell, ``why`` completes "<recipe> ...", ``fix``
    names the alternative."""

    short: str
    why: str
    fix: str
    found: Callable[[EnvProfile, Mapping[str, Any]], str | None]


def _unpriced_terminations(profile: EnvProfile, values: Mapping[str, Any]) -> str | None:
    if profile.terminates and values.get("allow_variable_horizon") is False:
        return f"can terminate, {profile.termination_evidence}"
    return None


def _vectorised_off_point_mass(profile: EnvProfile, values: Mapping[str, Any]) -> str | None:
    num_envs = values.get("num_envs")
    if isinstance(num_envs, int) and num_envs > 1 and profile.env_id != POINT_MASS:
        return f"num_envs={num_envs}"
    return None


_TERMINATIONS = Limit(
    "terminations",
    "has no absorbing state: on an env that terminates, the sign of its learned reward biases episode length "
    "(survival or dying)",
    "use recipes/gail or recipes/airl (absorbing state by default), or pass allow_variable_horizon=true for the "
    "biased variant",
    _unpriced_terminations,
)

_VECTORISED = Limit(
    "num_envs > 1",
    f"steps several envs side by side (num_envs > 1) on {POINT_MASS} only",
    "num_envs=1 (collector=multisync num_workers=N collects in parallel processes)",
    _vectorised_off_point_mass,
)

#: Recipe -> the env ids it is written for (refused by id, no env made).
ENVS_ONLY: dict[str, EnvsOnly] = {
    "gps": EnvsOnly(
        GPS_ENVS,
        "optimises trajectories through a differentiable model and the task's cost, written for "
        + ", ".join(GPS_ENVS)
        + " only",
        "use recipes/expert (SAC or PPO on the env's reward) for a policy on this env",
    ),
    "gcl_ilqr": EnvsOnly(
        ILQR_ENVS,
        "plans with iLQR through a dynamics source, written for " + " and ".join(ILQR_ENVS) + " only",
        "use recipes/gcl (the policy-gradient sampler) on this env",
    ),
    "maxent": EnvsOnly(
        TABULAR_WORLDS,
        "is tabular: exact dynamics of a grid world (" + ", ".join(TABULAR_WORLDS) + ")",
        "use recipes/gail, recipes/airl or recipes/iq_learn for a gymnasium or dm-control env",
    ),
    "conditional": EnvsOnly(
        (POINT_MASS,),
        f"imitates a command-conditioned expert on its own task {POINT_MASS} (a command per episode)",
        "use recipes/bc or recipes/dagger for plain imitation on this env",
    ),
}
#: Recipe -> what it cannot do on an env's profile (checked once the env is profiled, before torch loads).
LIMITS: dict[str, tuple[Limit, ...]] = {
    "dagger": (_VECTORISED,),
    "density": (_TERMINATIONS,),
    "preference": (_TERMINATIONS,),
}


def recipe_name(config_cls: type) -> str | None:
    """The recipe a config class belongs to: the directory of the file defining it (``recipes/gail/train.py`` ->
    ``gail``), or the class's ``RECIPE`` attribute."""
    name = getattr(config_cls, "RECIPE", None)
    if isinstance(name, str):
        return name
    module = sys.modules.get(config_cls.__module__)
    path = getattr(module, "__file__", None)
    return Path(path).parent.name if path else None


def derived_keys(config_cls: type) -> dict[str, Rule]:
    """``{command-line key: rule}`` of the keys a recipe derives from the env (empty for any other config)."""
    table = RECIPE_RULES.get(recipe_name(config_cls) or "", {})
    return {key: RULES[rule] for key, rule in table.items()}


def _values(schema: Any, cfg: Any) -> dict[str, Any]:
    return schema.by_name(cfg)


def _shown(value: Any) -> str:
    """A value as it is typed on the command line (``true``, ``null``, ``614400``)."""
    return "null" if value is None else str(value).lower() if isinstance(value, bool) else str(value)


def check_env_id_support(config_cls: type, env_id: str) -> None:
    """Refuse an env id a recipe is not written for (:data:`ENVS_ONLY`), with the alternative named; no env is made.

    Raises:
        ConfigError: ``env_id`` is not one of the recipe's envs.
    """
    name = recipe_name(config_cls) or ""
    only = ENVS_ONLY.get(name)
    if only is not None and env_id not in only.env_ids:
        raise ConfigError(f"env={env_id}: {name} {only.why}. Fix: {only.fix}.")


def check_env_override(schema: Any, argv: Sequence[str]) -> None:
    """:func:`check_env_id_support` on a command line's raw ``env=`` value, before the overrides are parsed (a
    recipe whose env key takes fixed choices, ``recipes/maxent``'s worlds, is then refused with the alternative
    named rather than with its list of choices).

    Raises:
        ConfigError: the env is not one of the recipe's.
    """
    spec = schema.paths.get("env.id")
    if spec is None:
        return
    for arg in argv:
        key, sep, raw = arg.partition("=")
        if sep and key.strip() in (spec.name, spec.path) and raw.strip():
            check_env_id_support(schema.config_cls, raw.strip())


def check_env_support(config_cls: type, values: Mapping[str, Any], profile: EnvProfile | None) -> None:
    """Refuse, with the alternative named, what the recipe cannot do on this env (run before training).

    Raises:
        ConfigError: what :data:`LIMITS` lists for
            the recipe (terminations for a recipe without an absorbing state, num_envs > 1 for DAgger off its
            task);
            ``collector=lean`` on a non-gymnasium env; a terminating env without the absorbing state and without
            ``allow_variable_horizon=true``.
    """
    if profile is None:
        return
    name = recipe_name(config_cls) or ""
    for limit in LIMITS.get(name, ()):
        found = limit.found(profile, values)
        if found is not None:
            raise ConfigError(f"env={profile.env_id}: {name} {limit.why} (this env: {found}). Fix: {limit.fix}.")
    if values.get("collector") == "lean" and profile.family == "dm_control":
        raise ConfigError(
            f"collector=lean: the lean collector steps gymnasium envs only, got env={profile.env_id}. "
            "Fix: collector=torchrl (or auto, which picks it for dm-control)."
        )
    if profile.terminates and values.get("absorbing_state") is False and values.get("allow_variable_horizon") is False:
        raise ConfigError(
            f"absorbing_state=false: env={profile.env_id} can terminate ({profile.termination_evidence}), and "
            "without the absorbing state the learned reward's sign biases episode length (survival or dying). "
            "Fix: absorbing_state=true (the default here), or pass allow_variable_horizon=true for the biased variant."
        )


def _learner_groups(cfg: Any) -> list[str]:
    """The groups of a recipe config that are an off-policy learner (:class:`~torchrl_irl.config.offpolicy.SACConfig`:
    SAC on continuous actions, soft Q-learning on discrete ones; ``recipes/dac``'s ``sac``, ``recipes/sqil``'s
    ``learner``)."""
    if not dataclasses.is_dataclass(cfg):
        return []
    return [f.name for f in dataclasses.fields(cfg) if isinstance(getattr(cfg, f.name), SACConfig)]


def check_learner_support(cfg: Any, profile: EnvProfile | None) -> None:
    """Refuse a changed key of the learner the env's actions do not train (SAC's ``activation``, ``alpha_init``,
    ``sac_fast_path`` on discrete actions, ``soft_q_alpha`` on continuous ones), in every learner group of a recipe
    config, against the recipe's declared defaults: :func:`~torchrl_irl.config.offpolicy.check_learner_keys` on the
    env's profile (run before training, and before torch loads).

    Raises:
        ConfigError: the key, the learner the env's actions train, and the fix.
    """
    groups = _learner_groups(cfg)
    if profile is None or not groups:
        return
    declared = type(cfg)()
    algo = (recipe_name(type(cfg)) or type(cfg).__name__).upper()
    actions = f"{profile.num_actions} discrete actions" if profile.discrete else "continuous actions"
    for name in groups:
        learner, default = getattr(cfg, name), getattr(declared, name)
        check_learner_keys(algo, profile.env_id, learner, discrete=profile.discrete, declared=default, actions=actions)


def apply_env_defaults(schema: Any, cfg: Any, explicit: set[str], *, log: bool = True) -> list[str]:
    """Set each derived key not in ``explicit`` (dotted paths the user gave) from the env's profile; return and log
    one line per derived key (what it chose and why); then :func:`check_env_support` and
    :func:`check_learner_support`.

    Args:
        schema: the config's :class:`~torchrl_irl.config.core.Schema`.
        cfg: the config instance, changed in place.
        explicit: dotted paths set on the command line (never derived).

    Keyword Args:
        log: log the profile and one line per key (the fast pre-check derives them silently; the run logs them).
    """
    rules = derived_keys(schema.config_cls)
    values = _values(schema, cfg)
    if "env.id" not in schema.paths:
        return []
    env_id = str(values[schema.paths["env.id"].name])
    check_env_id_support(schema.config_cls, env_id)  # by id: before any env is made
    checked = LIMITS.get(recipe_name(schema.config_cls) or "") or {"collector", "absorbing_state"} & set(values)
    if not rules and not checked and not _learner_groups(cfg):
        return []
    profile = profile_env(env_id)
    declared = schema.by_name(schema.config_cls())
    base = profile_env(str(declared[schema.paths["env.id"].name])) if rules else None
    lines = []
    if profile is not None and base is not None:
        if log:
            logger.info("env profile: %s", profile.describe())
        for key, rule in rules.items():
            spec = schema.keys.get(key)
            if spec is None:
                continue
            if spec.path in explicit:
                lines.append(f"{key}={_shown(values[key])}: set on the command line")
                continue
            value, why = rule.derive(profile, base, declared[key], values)
            value = schema.coerce(spec, value)
            schema.set(cfg, spec.path, value)
            values[key] = value
            lines.append(f"{key}={_shown(value)}: {why}")
        for line in lines if log else ():
            logger.info("env default: %s", line)
    check_env_support(schema.config_cls, values, profile)
    check_learner_support(cfg, profile)
    return lines
