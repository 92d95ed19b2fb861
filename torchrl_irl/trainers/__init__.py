"""Thin training loops and the helpers every recipe shares (config, run directory, logging, checkpoints)."""

from torchrl_irl.trainers.common import (
    GeneratorState,
    GracefulStop,
    RunContext,
    RunDirError,
    load_config,
    release_runs,
    run_cli,
    seed_everything,
    write_summary,
)
from torchrl_irl.trainers.dagger import DAggerTrainer
from torchrl_irl.trainers.expert import PPOTrainer, SACStep, SACTrainer
from torchrl_irl.trainers.maxent import TabularIRLTrainer

__all__ = [
    "DAggerTrainer",
    "GeneratorState",
    "GracefulStop",
    "PPOTrainer",
    "RunContext",
    "RunDirError",
    "SACStep",
    "SACTrainer",
    "TabularIRLTrainer",
    "load_config",
    "release_runs",
    "run_cli",
    "seed_everything",
    "write_summary",
]
