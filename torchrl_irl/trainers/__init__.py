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
from torchrl_irl.trainers.expert import PPOTrainer, SACStep, SACTrainer

__all__ = [
    "GeneratorState",
    "GracefulStop",
    "PPOTrainer",
    "RunContext",
    "RunDirError",
    "SACStep",
    "SACTrainer",
    "load_config",
    "release_runs",
    "run_cli",
    "seed_everything",
    "write_summary",
]
