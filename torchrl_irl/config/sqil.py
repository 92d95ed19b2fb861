"""Config groups of SQIL (``recipes/sqil``): the collector with its random warm-up, and the learner (SAC for
continuous actions, soft Q-learning for discrete ones) on the balanced, labelled replay.

They configure :func:`torchrl_irl.trainers.sqil.make_sqil_replay`, the learners of
:mod:`torchrl_irl.trainers.offpolicy` and :class:`~torchrl_irl.trainers.sqil.SQILTrainer`; they live here, beside
the other groups, because ``--help`` is answered before torch loads.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

from torchrl_irl.config.core import option

__all__ = ["SQILCollectorConfig", "SQILLearnerConfig"]


@dataclass
class SQILCollectorConfig:
    """The collector (lean for gymnasium ids, TorchRL's for dm-control); uniform random actions at first."""

    kind: Literal["auto", "lean", "torchrl"] = option(
        "auto",
        "auto: lean for gymnasium ids, torchrl otherwise | lean: GymVectorCollector | torchrl",
        alias="collector",
    )
    num_envs: int = option(1, "envs stepped side by side (a batch is summed over them)")
    frames_per_batch: int = option(50, "frames collected between update rounds (summed over num_envs)")
    total_frames: int = option(6000, "env steps of the whole run")
    init_random_frames: int = option(500, "frames of uniform random actions before the learned policy collects")


@dataclass
class SQILLearnerConfig:
    """SAC (continuous actions) or soft Q-learning (discrete) on batches of the balanced, labelled replay."""

    utd_ratio: float = option(1.0, "updates per collected frame after the warm-up")
    buffer_size: int = option(100000, "agent replay capacity (checkpoints store the filled rows only)")
    batch_size: int = option(128, "rows per update, demos and agent rows together")
    demo_fraction: float = option(0.5, "the demonstrations' share of every batch (SQIL: half)")
    hidden_sizes: list[int] = option([64, 64], "actor and Q MLP widths (MuJoCo: [256,256])")
    activation: Literal["relu", "tanh"] = option("relu", "SAC: actor hidden activation")
    gamma: float = option(0.99, "discount")
    tau: float = option(0.005, "target networks' soft-update rate")
    lr: float = option(1.0e-3, "Adam step size (actor, Q, temperature; MuJoCo: 3e-4)")
    alpha_init: float = option(1.0, "SAC: initial entropy temperature (learned to TorchRL's target entropy)")
    sac_fast_path: bool = option(True, "SAC: the same SACLoss objective on plain tensors (tests/trainers check it)")
    soft_q_alpha: float = option(0.01, "soft Q-learning: the fixed temperature of softmax(Q/alpha)")
    absorbing_state: bool = option(True, "a terminated transition goes to an absorbing state, its own replay row")
    allow_variable_horizon: bool = option(False, "without absorbing_state: accept terminations")
