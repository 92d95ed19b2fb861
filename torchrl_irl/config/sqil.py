"""Config group of SQIL (``recipes/sqil``) of its own: the learner (SAC for continuous actions, soft Q-learning for
discrete ones, :class:`~torchrl_irl.config.offpolicy.SACConfig`, the group DAC's learner is) with the balanced,
labelled replay's share of demonstrations and the absorbing state. The collector is the group DAC shares
(:class:`~torchrl_irl.config.offpolicy.OffPolicyCollectorConfig`); ``recipes/sqil/train.py`` states SQIL's
defaults of both.

They configure :func:`torchrl_irl.trainers.sqil.make_sqil_replay`, the learners of
:mod:`torchrl_irl.trainers.offpolicy` and :class:`~torchrl_irl.trainers.sqil.SQILTrainer`; they live here, beside
the other groups, because ``--help`` is answered before torch loads.
"""

from __future__ import annotations

from dataclasses import dataclass

from torchrl_irl.config.core import option
from torchrl_irl.config.offpolicy import SACConfig

__all__ = ["SQILLearnerConfig"]


@dataclass
class SQILLearnerConfig(SACConfig):
    """SAC (continuous actions) or soft Q-learning (discrete) on batches of the balanced, labelled replay."""

    demo_fraction: float = option(0.5, "the demonstrations' share of every batch (SQIL: half)")
    absorbing_state: bool = option(True, "a terminated transition goes to an absorbing state, its own replay row")
    allow_variable_horizon: bool = option(False, "without absorbing_state: accept terminations")
