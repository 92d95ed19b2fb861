"""Config groups of expert training (``recipes/expert``): the algorithm and its networks, the collection budget,
SAC (continuous actions), PPO (discrete actions), the evaluation and the export.

They configure :class:`~torchrl_irl.trainers.SACTrainer`, the PPO trainer of :mod:`torchrl_irl.trainers.expert` and
:func:`~torchrl_irl.data.experts.export_expert`; they live here, beside the other groups, because ``--help`` is
answered before torch loads.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

from torchrl_irl.config.core import option

__all__ = [
    "ExpertAgentConfig",
    "ExpertCollectorConfig",
    "ExpertEvalConfig",
    "ExpertExportConfig",
    "ExpertPPOConfig",
    "ExpertSACConfig",
]


@dataclass
class ExpertAgentConfig:
    """Which algorithm, and the networks and discount both share."""

    algo: Literal["auto", "sac", "ppo"] = option("auto", "auto: sac for continuous actions, ppo for discrete")
    hidden_sizes: list[int] = option([256, 256], "actor and critic MLP widths")
    gamma: float = option(0.99, "discount")


@dataclass
class ExpertCollectorConfig:
    """TorchRL's Collector on one env (random exploration); the run's frame budget."""

    total_frames: int = option(20000, "env steps of the whole run")
    frames_per_batch: int = option(1000, "SAC: env steps per collected batch")


@dataclass
class ExpertSACConfig:
    """TorchRL's SACLoss (two Q-nets, learned temperature) on a uniform replay (continuous actions)."""

    init_random_frames: int = option(5000, "uniformly random actions before the first update")
    utd_ratio: float = option(1.0, "gradient steps per collected frame")
    batch_size: int = option(256, "replay rows per gradient step")
    buffer_size: int = option(300000, "replay capacity (checkpoints store the filled rows only)")
    lr: float = option(3.0e-4, "Adam step size")
    tau: float = option(0.005, "target-network soft update")
    sac_fast_path: bool = option(True, "the same SACLoss step on plain tensors (tests/trainers check it equal)")


@dataclass
class ExpertPPOConfig:
    """TorchRL's ClipPPOLoss with GAE (discrete actions)."""

    frames_per_batch: int = option(2048, "env steps per batch", alias="ppo_frames_per_batch")
    epochs: int = option(10, "passes over each batch", alias="ppo_epochs")
    minibatch_size: int = option(64, "rows per gradient step", alias="ppo_minibatch_size")
    lr: float = option(3.0e-4, "Adam step size", alias="ppo_lr")
    entropy_coeff: float = option(0.0, "entropy bonus", alias="ppo_entropy_coeff")
    gae_lambda: float = option(0.95, "GAE lambda")
    clip_epsilon: float = option(0.2, "ratio clip")


@dataclass
class ExpertEvalConfig:
    """Deterministic evaluation on the env's reward (3 episodes during training)."""

    interval: int = option(
        2000, "env steps between evaluations (the export judges the curve from them: at least 4)", alias="eval_interval"
    )
    episodes: int = option(10, "episodes of the export's (or the final) evaluation", alias="eval_episodes")


@dataclass
class ExpertExportConfig:
    """The exported expert: weights, demonstrations, metadata.json."""

    enabled: bool = option(True, "export the expert at the end (false: evaluate it instead)", alias="export")
    export_dir: str | None = option(
        None, "null: the user's experts, read before the shipped ones ($TORCHRL_IRL_ASSETS, else the user data dir)"
    )
    num_demo_episodes: int = option(25, "deterministic demonstration episodes written")
