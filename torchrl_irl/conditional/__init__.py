"""Command-conditioned imitation (Codevilla et al. 2018, arXiv:1710.02410) on a small navigation task.

* :class:`PointMassNavEnv` -- a TorchRL env: a point mass told (``command`` in the observation tensordict) to
  reach goal A, B or C; :func:`make_scripted_expert` -- its PD-controller expert;
* :func:`make_conditional_actor` -- the branched policy (one head per command, selected by the command), the
  command-input baseline and an unconditioned baseline;
* :func:`collect_command_demos`, :func:`success_rate_per_command`.

The recipe is ``recipes/conditional/train.py``.
"""

from torchrl_irl.conditional.demos import collect_command_demos, success_rate_per_command
from torchrl_irl.conditional.env import (
    COMMAND_KEY,
    COMMAND_NAMES,
    GOALS,
    POINT_MASS_ENV_ID,
    PointMassNavEnv,
    ScriptedNavExpert,
    make_scripted_expert,
    point_mass_env,
)
from torchrl_irl.conditional.policy import POLICY_KINDS, BranchedNet, CommandInputNet, make_conditional_actor

__all__ = [
    "COMMAND_KEY",
    "COMMAND_NAMES",
    "GOALS",
    "POINT_MASS_ENV_ID",
    "POLICY_KINDS",
    "BranchedNet",
    "CommandInputNet",
    "PointMassNavEnv",
    "ScriptedNavExpert",
    "collect_command_demos",
    "make_conditional_actor",
    "make_scripted_expert",
    "point_mass_env",
    "success_rate_per_command",
]
