"""Thin training loops and the helpers every recipe shares (config, run directory, logging, checkpoints)."""

from torchrl_irl.trainers.adversarial import AdversarialTrainer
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
from torchrl_irl.trainers.onpolicy import OnPolicyTrainer

__all__ = [
    "AdversarialTrainer",
    "GeneratorState",
    "GracefulStop",
    "OnPolicyTrainer",
    "RunContext",
    "RunDirError",
    "load_config",
    "release_runs",
    "run_cli",
    "seed_everything",
    "write_summary",
]
