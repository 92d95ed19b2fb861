"""Demonstrations (TED memmap sets), shipped experts, validation and the TorchRL dataset registry hook."""

from torchrl_irl.data.demos import (
    DEMO_KEYS,
    EPISODE_KEY,
    STEP_KEY,
    collect_demos,
    demo_replay_buffer,
    episode_returns,
    load_demos,
    num_episodes,
    save_demos,
    select_episodes,
    subsample,
    terminated_episode_lengths,
    to_demos,
)
from torchrl_irl.data.experts import (
    assets_dir,
    available_experts,
    expert_dir,
    expert_roots,
    export_expert,
    load_demo_source,
    load_expert,
    load_expert_demos,
    load_metadata,
    shipped_assets_dir,
)
from torchrl_irl.data.registry import register as _register
from torchrl_irl.data.validate import (
    DemoValidationError,
    check_batch_size,
    infer_truncation,
    spec_summary,
    validate_demos,
)

_register()

__all__ = [
    "DEMO_KEYS",
    "EPISODE_KEY",
    "STEP_KEY",
    "DemoValidationError",
    "assets_dir",
    "available_experts",
    "check_batch_size",
    "collect_demos",
    "demo_replay_buffer",
    "episode_returns",
    "terminated_episode_lengths",
    "expert_dir",
    "expert_roots",
    "export_expert",
    "infer_truncation",
    "load_demo_source",
    "load_demos",
    "load_expert",
    "load_expert_demos",
    "load_metadata",
    "num_episodes",
    "save_demos",
    "select_episodes",
    "shipped_assets_dir",
    "spec_summary",
    "subsample",
    "to_demos",
    "validate_demos",
]
