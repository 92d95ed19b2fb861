"""DAgger (Ross, Gordon & Bagnell 2011, arXiv:1011.0686) as TorchRL parts.

* :class:`ExpertRelabel` -- a ``Transform`` (collector ``postproc``) writing the expert's action beside the
  executed one, one expert call per batch;
* :class:`MixturePolicy` -- ``π_i = β_i π* + (1 − β_i) π̂_i``, per step, recording who acted;
* schedules for ``β_i`` (:mod:`torchrl_irl.dagger.schedules`);
* :class:`AggregatedDataset` -- ``D ← D ∪ D_i`` in a TorchRL replay buffer, with each row's round.

The loop that joins them is :class:`torchrl_irl.trainers.dagger.DAggerTrainer`; the recipe is
``recipes/dagger/train.py``.
"""

from torchrl_irl.dagger.aggregate import ROUND_KEY, AggregatedDataset
from torchrl_irl.dagger.mixture import EXPERT_ACTED_KEY, MixturePolicy
from torchrl_irl.dagger.relabel import EXPERT_ACTION_KEY, ExpertRelabel
from torchrl_irl.dagger.schedules import (
    SCHEDULES,
    BetaSchedule,
    ConstantSchedule,
    ExpertFirstSchedule,
    ExponentialSchedule,
    LinearSchedule,
    make_schedule,
)

__all__ = [
    "EXPERT_ACTED_KEY",
    "EXPERT_ACTION_KEY",
    "ROUND_KEY",
    "SCHEDULES",
    "AggregatedDataset",
    "BetaSchedule",
    "ConstantSchedule",
    "ExpertFirstSchedule",
    "ExpertRelabel",
    "ExponentialSchedule",
    "LinearSchedule",
    "MixturePolicy",
    "make_schedule",
]
