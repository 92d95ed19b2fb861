"""The typed builders: what they build from a group, and the rules they state."""

from __future__ import annotations

import logging

import torch

from torchrl_irl.config import CollectorConfig
from torchrl_irl.envs import make_env
from torchrl_irl.networks import make_actor
from torchrl_irl.trainers.builders import make_collector


def test_a_budget_that_is_not_whole_batches_is_rounded_up_and_said(caplog):
    env = make_env("Pendulum-v1")
    actor = make_actor(env.action_spec, 3, hidden_sizes=(8,), in_key="observation")
    with torch.no_grad():
        actor(env.reset())
    cfg = CollectorConfig(kind="lean", num_envs=2, frames_per_batch=8, total_frames=20)
    with caplog.at_level(logging.WARNING):
        collector = make_collector(cfg, "Pendulum-v1", actor, obs_norm=None, seed=0)
    assert "collects 3 batches (24 frames)" in caplog.text
    assert sum(batch.numel() for batch in collector) == 24
