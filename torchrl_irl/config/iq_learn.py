"""Config groups of IQ-Learn (``recipes/iq_learn``): the objective and its optimiser, and the agent's side of the
online variant (TorchRL Collector and replay).

They configure :class:`~torchrl_irl.objectives.IQLearnLoss`, :class:`~torchrl_irl.trainers.iq_learn.IQLearnUpdate` and
:class:`~torchrl_irl.trainers.iq_learn.IQLearnTrainer`; they live here, beside the other groups, because ``--help``
is answered before torch loads.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

from torchrl_irl.config.core import option

__all__ = ["IQConfig", "IQOnlineConfig"]


@dataclass
class IQConfig:
    """The IQ-Learn objective (torchrl_irl.objectives.IQLearnLoss) and its optimiser."""

    online: bool = option(False, "false: demonstrations only | true: plus an agent replay (TorchRL Collector)")
    num_steps: int = option(3000, "offline: gradient steps; online: env frames of the whole run")
    batch_size: int = option(256, "expert rows per gradient step (online: as many agent rows)")
    gamma: float = option(0.99, "discount")
    alpha: float = option(0.01, "entropy temperature (soft-Q policy softmax(Q/alpha); SAC-style actor)")
    value_loss: Literal["value", "value_expert", "v0"] = option(
        "value_expert", "value: expert + agent states (online) | value_expert, v0: expert states only (offline)"
    )
    regularizer: Literal["expert", "all", "none"] = option("expert", "rows of the chi2 term (all: expert + agent)")
    regularizer_alpha: float = option(0.5, "chi2 weight: the term is r_Q^2 / (4 regularizer_alpha)")
    use_target_network: bool = option(True, "V(s') from a soft-updated target Q-network")
    bc_coef: float = option(0.0, "continuous: weight of -log pi(a_E|s) on expert rows in the actor loss (0: none)")
    tau: float = option(0.005, "target update rate")
    critic_lr: float = option(3.0e-4, "Adam step size of the Q-network")
    actor_lr: float = option(3.0e-4, "Adam step size of the SAC-style actor (continuous actions)")
    hidden_sizes: list[int] = option([64, 64], "Q-network and actor MLP widths")
    fast_path: bool = option(
        True, "continuous: the same IQLearnLoss step on plain tensors (tests/trainers check it equal)"
    )
    log_interval: int = option(100, "offline: gradient steps between logs (checkpoints fall on these)")


@dataclass
class IQOnlineConfig:
    """The agent's side (online=true only): TorchRL Collector and replay."""

    frames_per_batch: int = option(200, "env steps per collected batch")
    init_random_frames: int = option(1000, "frames collected before the first gradient step")
    utd_ratio: float = option(1.0, "gradient steps per collected frame")
    buffer_size: int = option(100000, "agent replay capacity")
