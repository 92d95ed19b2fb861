"""Optimal control in torch: LQR, iLQR and dynamics derivatives from three sources (torch model, MuJoCo finite
differences, fitted linear-Gaussian), used by Guided Policy Search."""

from torchrl_irl.control.costs import InvertedPendulumCost, PendulumCost, QuadraticCost, ReacherCost
from torchrl_irl.control.dynamics import (
    Dynamics,
    LinearGaussianDynamics,
    MujocoDynamics,
    PendulumDynamics,
    SampledDynamics,
    TorchDynamics,
    angle_normalize,
)
from torchrl_irl.control.ilqr import ILQR, ILQRResult, TrajectoryCost, quadratize, trajectory_cost
from torchrl_irl.control.lqr import LQRGains, lqr_backward, solve_lqr

__all__ = [
    "ILQR",
    "Dynamics",
    "ILQRResult",
    "InvertedPendulumCost",
    "LQRGains",
    "LinearGaussianDynamics",
    "MujocoDynamics",
    "PendulumCost",
    "PendulumDynamics",
    "QuadraticCost",
    "SampledDynamics",
    "ReacherCost",
    "TorchDynamics",
    "TrajectoryCost",
    "angle_normalize",
    "lqr_backward",
    "quadratize",
    "solve_lqr",
    "trajectory_cost",
]
