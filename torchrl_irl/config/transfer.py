"""Config groups of the recipes that train a fresh policy, on the env's reward or on one an IRL run exported
(``recipes/trpo``, ``recipes/reward_transfer``): the env with changed physics, and where the reward comes from.

They configure :func:`~torchrl_irl.envs.dynamics_env_id` and
:meth:`~torchrl_irl.rewards.transform.LearnedReward.from_run`; they live here, beside the other groups, because
``--help`` is answered before torch loads.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

from torchrl_irl.config.core import option
from torchrl_irl.config.groups import EnvConfig

__all__ = ["DynamicsEnvConfig", "RewardSourceConfig", "TransferRewardConfig"]


@dataclass
class DynamicsEnvConfig(EnvConfig):
    """The task, its physics (as registered, or changed) and the run's seed."""

    dynamics: str = option(
        "",
        "changed physics (torchrl_irl.envs.parse_dynamics), e.g. m=2.0 or mass:torso=1.5,gear:bfoot=0; '': as registered",
    )


@dataclass
class RewardSourceConfig:
    """A reward exported by an IRL run (LearnedReward.from_run); never the env's reward."""

    reward_from: str | None = option(
        None, "a run directory of recipes/{gail,airl,dac,gcl,iq_learn}/train.py (or its reward/)"
    )
    reward_form: str | None = option(
        None, "null: the form it was trained with | AIRL: airl (f - log pi of the new policy), g (transferable), f"
    )


@dataclass
class TransferRewardConfig(RewardSourceConfig):
    """The learned reward (required; never the env's) and MaxEnt RL on it."""

    reward_normalize: Literal["artefact", "none", "standard", "scale"] = option(
        "artefact", "artefact: the mode it was trained with | none | standard | scale"
    )
    entropy_alpha: float = option(
        0.0, "MaxEnt RL: train on r - alpha * log pi(a|s) (0: plain RL; form airl already holds alpha 1)", low=0.0
    )
