"""Config groups the off-policy recipes share (``recipes/dac``, ``recipes/sqil``): the collector with its random
warm-up, and the learner on the replay (SAC for continuous actions, soft Q-learning for discrete ones); and
:func:`check_learner_keys`, which refuses a changed key of the learner the action space does not train.

Each recipe states its own defaults with :func:`~torchrl_irl.config.group` (SQIL's collector:
``group(OffPolicyCollectorConfig, total_frames=6000, init_random_frames=500)``). The check runs in the recipes'
fast pre-check and in :func:`torchrl_irl.config.load` (:func:`~torchrl_irl.config.env_defaults.apply_env_defaults`,
on the env's profile) and in :func:`~torchrl_irl.trainers.dac_builders.check_dac_inputs` (on the action spec).
Imports only the standard library, like every config module.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import asdict, dataclass
from typing import Any, Literal

from torchrl_irl.config.core import ConfigError, option

__all__ = ["SAC_ONLY_KEYS", "SOFT_Q_ONLY_KEYS", "OffPolicyCollectorConfig", "SACConfig", "check_learner_keys"]


@dataclass
class OffPolicyCollectorConfig:
    """The collector (lean for gymnasium ids, TorchRL's for dm-control); uniform random actions at first."""

    kind: Literal["auto", "lean", "torchrl"] = option(
        "auto",
        "auto: lean for gymnasium ids, torchrl otherwise | lean: GymVectorCollector | torchrl",
        alias="collector",
    )
    num_envs: int = option(1, "envs stepped side by side (a batch is summed over them)")
    frames_per_batch: int = option(50, "frames collected between update rounds (summed over num_envs)")
    total_frames: int = option(12000, "env steps of the whole run")
    init_random_frames: int = option(1000, "frames of uniform random actions before the learned policy collects")


@dataclass
class SACConfig:
    """The learner on a replay of agent transitions (no reward stored): TorchRL's SACLoss + SoftUpdate on continuous
    actions, soft Q-learning (SoftQLoss + SoftUpdate, policy softmax(Q/alpha)) on discrete ones."""

    utd_ratio: float = option(1.0, "learner steps per collected frame after the warm-up")
    buffer_size: int = option(100000, "agent replay capacity (checkpoints store the filled rows only)")
    batch_size: int = option(256, "rows per learner step, drawn from the replay")
    hidden_sizes: list[int] = option([256, 256], "actor and twin-Q MLP widths (discrete: the Q-network's)")
    activation: Literal["relu", "tanh"] = option("relu", "SAC: actor hidden activation")
    gamma: float = option(0.99, "discount")
    tau: float = option(0.005, "target networks' soft-update rate")
    lr: float = option(3.0e-4, "Adam step size of actor, twin Q and temperature (discrete: of the Q-network)")
    alpha_init: float = option(1.0, "SAC: initial entropy temperature (learned to TorchRL's target entropy)")
    sac_fast_path: bool = option(True, "SAC: the same SACLoss objective on plain tensors (tests/trainers check it)")
    soft_q_alpha: float = option(0.01, "soft Q-learning (discrete actions): the fixed temperature of softmax(Q/alpha)")


#: The learner keys that mean something for one learner only: SAC's (continuous actions), soft Q-learning's (discrete).
SAC_ONLY_KEYS = ("activation", "alpha_init", "sac_fast_path")
SOFT_Q_ONLY_KEYS = ("soft_q_alpha",)


def check_learner_keys(
    algo: str,
    env_id: str,
    learner: SACConfig,
    *,
    discrete: bool,
    declared: SACConfig | None = None,
    actions: str | None = None,
) -> None:
    """Refuse a key of the learner the action space does not train, changed from its declared default: SAC's
    ``activation``, ``alpha_init``, ``sac_fast_path`` on discrete actions (the learner is soft Q-learning),
    ``soft_q_alpha`` on continuous ones (the learner is SAC). It would do nothing, so it is not ignored silently.

    Args:
        algo: the recipe, as the message names it (``"DAC"``, ``"SQIL"``).
        env_id: the env, as the message names it.
        learner: the learner group as configured.

    Keyword Args:
        discrete: whether the env's actions are discrete.
        declared: the recipe's declared learner group (its defaults; ``None``: :class:`SACConfig`'s own).
        actions: how the message describes the actions (default ``"discrete actions"`` / ``"continuous actions"``).

    Raises:
        ConfigError: a changed key of the other learner; the message names the key, the learner and the fix.
    """
    defaults: Mapping[str, Any] = asdict(declared if declared is not None else SACConfig())
    unused = SAC_ONLY_KEYS if discrete else SOFT_Q_ONLY_KEYS
    changed = [k for k in unused if getattr(learner, k) != defaults[k]]
    if not changed:
        return
    actions = actions or ("discrete actions" if discrete else "continuous actions")
    kind = "soft Q-learning" if discrete else "SAC"
    shown = ", ".join(f"{k}={getattr(learner, k)}" for k in changed)
    default = ", ".join(f"{k}={defaults[k]}" for k in changed)
    why = "the soft-Q temperature is soft_q_alpha" if discrete else "SAC's temperature is learned"
    raise ConfigError(
        f"{shown}: {env_id} has {actions}, where {algo}'s learner is {kind}, which does not read "
        f"{'it' if len(changed) == 1 else 'them'}; leave {', '.join(changed)} at the default ({default}; {why})."
    )
