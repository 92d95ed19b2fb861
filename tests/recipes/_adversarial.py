"""Shared helpers of the GAIL / AIRL recipe tests: tiny overrides, checkpoint reading, poisoned demos."""

from __future__ import annotations

import shutil
from pathlib import Path

import torch

from torchrl_irl.data import shipped_assets_dir

# Each run: 2 envs x 128 steps per batch, tiny networks, one update of each kind per batch.
TINY = [
    "env=Pendulum-v1",
    "num_demos=2",
    "num_envs=2",
    "frames_per_batch=256",
    "hidden_sizes=[16,16]",
    "ppo_epochs=1",
    "minibatch_size=128",
    "critic_epochs=1",
    "critic_minibatch_size=128",
    "cg_iters=3",
    "num_discriminator_updates=1",
    "discriminator_batch_size=64",
    "eval_interval=512",
    "eval_episodes=1",
    "final_eval_episodes=1",
    "checkpoint_interval=256",
    "progress=false",
    "num_threads=1",
]


def latest_checkpoint(run_dir: Path) -> Path:
    return sorted((Path(run_dir) / "checkpoints").glob("checkpoint-*"))[-1]


def read_component(run_dir: Path, name: str):
    from torchrl.checkpoint import Checkpoint

    return Checkpoint.read_component(latest_checkpoint(run_dir), name)


def assert_same(a, b, path: str = "") -> None:
    """Recursive bitwise equality of nested state dicts (tensors, numbers, lists, dicts)."""
    if isinstance(a, torch.Tensor) or isinstance(b, torch.Tensor):
        a, b = torch.as_tensor(a), torch.as_tensor(b)
        assert a.shape == b.shape and a.dtype == b.dtype and torch.equal(a, b), path
    elif isinstance(a, dict):
        assert a.keys() == b.keys(), path
        for k in a:
            assert_same(a[k], b[k], f"{path}/{k}")
    elif isinstance(a, (list, tuple)):
        assert len(a) == len(b), path
        for i, (x, y) in enumerate(zip(a, b, strict=True)):
            assert_same(x, y, f"{path}[{i}]")
    else:
        assert a == b, path


def poisoned_expert_root(tmp_path: Path, env_id: str = "Pendulum-v1") -> Path:
    """A copy of the shipped expert whose demos' env reward is all NaN (IRL must never read it)."""
    from torchrl_irl.data.demos import load_demo_spec, load_demos, save_demos

    root = tmp_path / "experts"
    shutil.copytree(shipped_assets_dir() / env_id, root / env_id)
    demo_dir = root / env_id / "demos"
    demos = load_demos(demo_dir)
    demos["next", "reward"] = torch.full_like(demos["next", "reward"], float("nan"))
    save_demos(demos, demo_dir, spec=load_demo_spec(demo_dir))
    return root


def assert_reward_export(run_dir: Path, frames: int, network_component: str | None = None) -> None:
    """The run exported its learned reward: ``LearnedReward.from_run`` reproduces the trained transform's values
    on the stored probe exactly, and (given ``network_component``) holds the checkpoint's final weights."""
    from torchrl_irl.rewards.artefact import probe_transitions, read_reward
    from torchrl_irl.rewards.transform import LearnedReward

    spec, state = read_reward(run_dir)
    assert spec["frames"] == frames and spec["description"]
    loaded = LearnedReward.from_run(run_dir)
    transitions, trained = probe_transitions(state)
    assert "observation_norm" not in transitions.keys()  # the loaded reward reads raw env keys
    assert torch.equal(loaded.compute_reward(transitions), trained)
    if network_component is not None:
        assert_same(dict(read_component(run_dir, network_component)), state["network"])
