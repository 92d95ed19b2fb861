"""Config groups of DAC (``recipes/dac``) of its own: the discriminator (GAIL's or AIRL's) and the reward it gives
the learner, and the early stop. The collector with its random warm-up and the learner on the replay (SAC for
continuous actions, soft Q-learning for discrete ones) are the groups DAC shares with SQIL
(:mod:`torchrl_irl.config.offpolicy`).

They configure :func:`torchrl_irl.trainers.dac_builders.make_dac_discriminator` and
:class:`~torchrl_irl.trainers.dac.DACTrainer`; they live here, beside the other groups, because ``--help`` is
answered before torch loads.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

from torchrl_irl.config.core import option

__all__ = ["DACDiscriminatorConfig", "StopConfig"]


@dataclass
class DACDiscriminatorConfig:
    """The discriminator (agent side from the replay, expert side from the demos) and the reward it gives the
    learner; a discrete action is read as its one-hot vector."""

    kind: Literal["gail", "airl"] = option(
        "gail",
        "gail: GAILDiscriminatorLoss (the DAC paper) | airl: D = exp f / (exp f + pi), the learner trained on f",
        alias="discriminator",
    )
    inputs: Literal["state_action", "state", "state_next_state"] = option(
        "state_action", "gail: what D reads", alias="discriminator_inputs"
    )
    hidden_sizes: list[int] = option([64, 64], "gail: MLP widths", alias="discriminator_hidden_sizes")
    state_only: bool = option(False, "airl: g(s) instead of g(s, a) (the disentangled reward that transfers)")
    g_hidden_sizes: list[int] = option([64, 64], "airl: f = g(s[,a]) + gamma h(s') - h(s), shaping discount gamma")
    h_hidden_sizes: list[int] = option([64, 64], "airl: the potential h")
    action_bound_eps: float = option(1.0e-6, "airl: expert actions on a tanh bound are clamped this close for log pi")
    lr: float = option(3.0e-4, "Adam step size", alias="discriminator_lr")
    every: int = option(1, "one discriminator step every k learner steps", alias="discriminator_every")
    batch_size: int = option(256, "rows per side per step", alias="discriminator_batch_size")
    gradient_penalty_coeff: float = option(10.0, "gradient penalty on real states (absorbing rows left out)")
    entropy_coeff: float = option(0.0, "Bernoulli-entropy bonus", alias="discriminator_entropy_coeff")
    reward_form: Literal["logit", "gail", "log_d"] = option(
        "logit", "gail only: logit: log D - log(1-D) (DAC) | gail: -log(1-D) > 0 | log_d: log D < 0"
    )
    absorbing_state: bool = option(True, "a terminated transition goes to an absorbing state, its own replay entry")
    allow_variable_horizon: bool = option(False, "without absorbing_state: accept terminations (survival bias)")


@dataclass
class StopConfig:
    """Ending the run before its budget."""

    at_score: float | None = option(
        None, "stop once stop_patience evaluations in a row reach it", alias="stop_at_score"
    )
    patience: int = option(2, "consecutive evaluations at or above stop_at_score", alias="stop_patience")
