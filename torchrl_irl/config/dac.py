"""Config groups of DAC (``recipes/dac``): the collector with its random warm-up, the learner on the replay (SAC
for continuous actions, soft Q-learning for discrete ones), the discriminator (GAIL's or AIRL's) and the reward it
gives the learner, and the early stop.

They configure :func:`torchrl_irl.trainers.dac_builders.make_dac_discriminator`,
:func:`~torchrl_irl.trainers.dac_builders.make_sac_update` (continuous),
:func:`~torchrl_irl.trainers.offpolicy.make_soft_q_update` (discrete) and :class:`~torchrl_irl.trainers.dac.DACTrainer`
(:func:`~torchrl_irl.trainers.dac_builders.check_dac_inputs` refuses a changed key of the other learner); they
live here, beside the other groups, because ``--help`` is answered before torch loads.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

from torchrl_irl.config.core import option

__all__ = ["DACCollectorConfig", "DACDiscriminatorConfig", "SACConfig", "StopConfig"]


@dataclass
class DACCollectorConfig:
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
    buffer_size: int = option(100000, "replay capacity (checkpoints store the filled rows only)")
    batch_size: int = option(256, "learner batch, drawn uniformly from the replay")
    hidden_sizes: list[int] = option([256, 256], "actor and twin-Q MLP widths (discrete: the Q-network's)")
    activation: Literal["relu", "tanh"] = option("relu", "SAC: actor hidden activation")
    gamma: float = option(0.99, "discount (and AIRL's shaping discount)")
    tau: float = option(0.005, "target networks' soft-update rate")
    lr: float = option(3.0e-4, "Adam step size of actor, twin Q and temperature (discrete: of the Q-network)")
    alpha_init: float = option(1.0, "SAC: initial entropy temperature (learned to TorchRL's target entropy)")
    sac_fast_path: bool = option(True, "SAC: the same SACLoss objective on plain tensors (tests/trainers check it)")
    soft_q_alpha: float = option(0.01, "soft Q-learning (discrete actions): the fixed temperature of softmax(Q/alpha)")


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
