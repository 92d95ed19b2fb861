"""The recipes' command line, answered before the heavy imports: ``--help``, override checks, ``--debug``.

Each ``recipes/<algo>/train.py`` starts with::

    if __name__ == "__main__":
        from torchrl_irl.cli import preflight

        preflight(Config, prog="python recipes/<algo>/train.py")

with the recipe's typed ``Config`` (:mod:`torchrl_irl.config`) defined above it; this imports only OmegaConf and YAML (and gymnasium's registry for an ``env=`` override), so ``--help`` and a
bad override (``total_frames=abc``, ``resume=maybe``, an env id gymnasium does not know) get their answer in
about a second rather than after torch and TorchRL load. The env is profiled there too (gymnasium or dm-control
alone, :mod:`torchrl_irl.config.env_defaults`): what the recipe cannot do on it (an env it is not written for, by
id: GPS, GCL-iLQR, MaxEnt, conditional; the lean collector on dm-control; a terminating env without the absorbing
state nor ``allow_variable_horizon=true``; DAC's and SQIL's SAC-only keys changed on discrete actions, or
``soft_q_alpha`` on continuous ones) is refused before the heavy imports, with the alternative named. Errors print one line and exit 2; ``--debug`` shows
the traceback instead. :func:`torchrl_irl.trainers.exits.run_cli` does the same for errors found later.
"""

from __future__ import annotations

import difflib
import logging
import sys
from collections.abc import Sequence

from torchrl_irl.config import ConfigError, schema_of
from torchrl_irl.config.env_defaults import apply_env_defaults, check_env_override
from torchrl_irl.physics import DM_CONTROL_PREFIX

__all__ = ["EXIT_USAGE", "check_env_id", "fail", "preflight"]

EXIT_USAGE = 2


#: The recipes' log line: time, logger, level, message.
LOG_FORMAT = "%(asctime)s %(name)s %(levelname)s %(message)s"


def configure_logging() -> None:
    """Log INFO and above to stderr in :data:`LOG_FORMAT`, once, before any import can claim the root logger.

    A library that logs through the root before it is configured (dm-control's absl warnings when a MuJoCo model
    compiles) makes Python install a bare WARNING-level handler there, after which ``logging.basicConfig`` does
    nothing: every INFO line of the run (derived defaults, evaluations) would be lost. The recipes call this first.
    Under a host that already configured logging (pytest, a notebook) it changes nothing.
    """
    logging.basicConfig(level=logging.INFO, format=LOG_FORMAT)
    logging.getLogger("absl").setLevel(logging.WARNING)  # dm-control's OpenGL/MuJoCo version chatter


def fail(err: BaseException, *, debug: bool) -> None:
    """One line on stderr and exit 2 (``debug``: re-raise, full traceback)."""
    if debug:
        raise err
    sys.stderr.write(f"error: {err}\n(add --debug for the traceback)\n")
    raise SystemExit(EXIT_USAGE)


#: Env ids of the library's own TorchRL envs (``torchrl_irl.conditional.env.POINT_MASS_ENV_ID``; cli sits below
#: that package, so the id is repeated here and ``tests/test_cli_env_ids.py`` keeps the two equal).
OWN_ENV_IDS = ("PointMassNav-v0",)


def check_env_id(env_id: str) -> None:
    """Refuse an env id that neither gymnasium, the dm-control naming nor the library's own envs know.

    Raises:
        ConfigError: the id is unknown (the message lists the closest ids).
    """
    if env_id in OWN_ENV_IDS:
        return
    if env_id.startswith(DM_CONTROL_PREFIX):
        if "-" not in env_id[len(DM_CONTROL_PREFIX) :]:
            raise ConfigError(f"env={env_id}: expected dm_control/<domain>-<task>, e.g. env=dm_control/cheetah-run.")
        return
    import gymnasium

    ids = list(gymnasium.envs.registry)
    if env_id in ids:
        return
    close = difflib.get_close_matches(env_id, ids, n=3)
    hint = f" Closest gymnasium ids: {', '.join(close)}." if close else ""
    raise ConfigError(
        f"env={env_id}: gymnasium does not know this id (not registered).{hint} "
        "dm-control tasks are written dm_control/<domain>-<task>."
    )


#: How the running recipe was invoked, when not as ``python recipes/<algo>/train.py`` (the ``torchrl-irl`` command
#: sets it to ``torchrl-irl <algo>``), for ``--help``.
INVOKED_AS: str | None = None


def _is_registered(env_id: object) -> bool:
    """Whether a recipe's default env is a gymnasium / dm-control id (so an ``env=`` override is checked as one)."""
    if not isinstance(env_id, str):
        return False
    if env_id.startswith(DM_CONTROL_PREFIX) or env_id in OWN_ENV_IDS:
        return True
    import gymnasium

    return env_id in gymnasium.envs.registry


def preflight(config: type, argv: Sequence[str] | None = None, *, prog: str | None = None) -> None:
    """Answer ``--help`` (exit 0) or a bad override (one line, exit 2) before the recipe imports anything heavy.

    Args:
        config: the recipe's typed config class (:mod:`torchrl_irl.config`).
        argv: the command line (default ``sys.argv[1:]``).
        prog: how the command is shown in ``--help``.
    """
    configure_logging()
    argv = list(sys.argv[1:] if argv is None else argv)
    debug = "--debug" in argv
    if not isinstance(config, type):
        raise TypeError(
            f"preflight: expected the recipe's typed Config class, got {type(config).__name__} {config!r}; "
            "define the recipe's Config with torchrl_irl.config (config.yaml is rendered from it)."
        )
    schema = schema_of(config)
    if "--help" in argv or "-h" in argv:
        doc = (sys.modules[config.__module__].__doc__ or "").strip()
        sys.stdout.write(schema.help(INVOKED_AS or prog or "python train.py", doc))
        raise SystemExit(0)
    try:
        argv = [a for a in argv if a != "--debug"]
        check_env_override(schema, argv)  # an env the recipe is not written for: by id, no env made
        overrides = schema.parse(argv)
        default_env = schema.paths["env.id"].default if "env.id" in schema.paths else None
        if "env.id" in overrides and _is_registered(default_env):
            check_env_id(overrides["env.id"])
        # the env-derived defaults and what the recipe cannot do on the env: known here, before torch loads
        apply_env_defaults(schema, schema.from_flat(overrides), set(overrides), log=False)
    except ConfigError as err:
        fail(err, debug=debug)
