"""Expose the shipped demonstrations through TorchRL's dataset registry.

>>> from torchrl.data.datasets import load_dataset
>>> import torchrl_irl.data  # registers the "torchrl_irl" prefix
>>> rb = load_dataset("torchrl_irl:Pendulum-v1", batch_size=64)
>>> batch = rb.sample()
"""

from __future__ import annotations

from torchrl.data.datasets import register_dataset

from torchrl_irl.data.demos import demo_replay_buffer, select_episodes
from torchrl_irl.data.experts import load_expert_demos

PREFIX = "torchrl_irl"


def shipped_demos(dataset_id: str, *, batch_size: int = 256, num_demos: int | None = None, root=None):
    """Factory used by ``load_dataset("torchrl_irl:<env-id>")``: a replay buffer over the shipped demos."""
    demos = load_expert_demos(dataset_id, root=root)
    if num_demos is not None:
        demos = select_episodes(demos, num_demos)
    return demo_replay_buffer(demos, batch_size)


def register() -> None:
    register_dataset(PREFIX, shipped_demos, replace=True)
