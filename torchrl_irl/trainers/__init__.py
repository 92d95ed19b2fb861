"""Thin training loops and the helpers every recipe shares (config, run directory, logging, checkpoints)."""

from torchrl_irl.trainers.common import (
    GeneratorState,
    GracefulStop,
    RunContext,
    RunDirError,
    load_config,
    release_runs,
    seed_everything,
    write_summary,
)
from torchrl_irl.trainers.dac import DACTrainer, StopAtScore
from torchrl_irl.trainers.exits import run_cli
from torchrl_irl.trainers.gcl_ilqr import GCLILQRTrainer
from torchrl_irl.trainers.gps import GPSTrainer

__all__ = [
    "DACTrainer",
    "GCLILQRTrainer",
    "GPSTrainer",
    "GeneratorState",
    "GracefulStop",
    "RunContext",
    "RunDirError",
    "load_config",
    "release_runs",
    "run_cli",
    "StopAtScore",
    "seed_everything",
    "write_summary",
]
