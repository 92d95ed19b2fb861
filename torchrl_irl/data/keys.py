"""The column names and file names of a demonstration set on disk (see :mod:`torchrl_irl.data.demos`).

One small module so that saving, loading, validation and the shipped experts name the same keys without
importing each other.
"""

from __future__ import annotations

EPISODE_KEY = "episode"
STEP_KEY = "step"
DEMO_KEYS = (
    "observation",
    "action",
    EPISODE_KEY,
    STEP_KEY,
    ("next", "observation"),
    ("next", "reward"),
    ("next", "done"),
    ("next", "terminated"),
    ("next", "truncated"),
)
SPEC_FILE = "demo_spec.json"
METADATA_FILE = "metadata.json"  # optional in a user's demo directory: expert/random returns

__all__ = ["DEMO_KEYS", "EPISODE_KEY", "METADATA_FILE", "SPEC_FILE", "STEP_KEY"]
