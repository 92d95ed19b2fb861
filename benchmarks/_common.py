"""Shared helpers for benchmarks: recipe loading, machine/commit stamp, markdown tables."""

from __future__ import annotations

import importlib.util
import platform
import subprocess
import sys
import time
from pathlib import Path

import torch

ROOT = Path(__file__).resolve().parents[1]
RESULTS = ROOT / "benchmarks" / "results"


def load_recipe(name: str):
    path = ROOT / "recipes" / name / "train.py"
    spec = importlib.util.spec_from_file_location(f"recipe_{name}", path)
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module
    spec.loader.exec_module(module)
    return module


def commit() -> str:
    try:
        sha = subprocess.check_output(["git", "rev-parse", "--short", "HEAD"], cwd=ROOT, text=True).strip()
        # A benchmark's own outputs (benchmarks/results) are not code: writing them does not make the run "dirty".
        dirty = subprocess.check_output(
            ["git", "status", "--porcelain", "--untracked-files=no", "--", ".", ":!benchmarks/results"],
            cwd=ROOT,
            text=True,
        )
        return sha + ("+dirty" if dirty.strip() else "")
    except (OSError, subprocess.CalledProcessError):
        return "unknown"


def machine() -> str:
    cpu = platform.processor() or "cpu"
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    import os

    return f"{cpu}, {os.cpu_count()} cores, torch {torch.__version__}, {platform.system()}"


_START_COMMIT = commit()  # the code a benchmark runs is the code at its start


def stamp() -> str:
    """``commit `<sha>`, machine: ...``: the commit the benchmark started from (and HEAD, if it moved since)."""
    now = commit()
    moved = f" (HEAD at the end: `{now}`)" if now != _START_COMMIT else ""
    return f"commit `{_START_COMMIT}`{moved}, machine: {machine()}"


def mean_std(xs: list[float]) -> str:
    t = torch.tensor(xs, dtype=torch.float64)
    std = float(t.std(unbiased=False)) if len(xs) > 1 else 0.0
    return f"{float(t.mean()):.2f} ± {std:.2f}"


def write_result(name: str, text: str) -> Path:
    RESULTS.mkdir(parents=True, exist_ok=True)
    path = RESULTS / name
    path.write_text(text)
    return path


def raw_gym_steps_per_s(env_id: str, steps: int = 3000) -> tuple[float, float]:
    """Random-action gymnasium stepping (wall, CPU), the yardstick of the machine's load.

    Needs only gymnasium: benchmarks/imitation_gail.py calls it inside imitation's own venv.
    """
    import gymnasium as gym

    env = gym.make(env_id)
    env.reset(seed=0)
    env.action_space.seed(0)
    t, c = time.perf_counter(), time.process_time()
    for _ in range(steps):
        _, _, term, trunc, _ = env.step(env.action_space.sample())
        if term or trunc:
            env.reset()
    return steps / (time.perf_counter() - t), steps / (time.process_time() - c)


def seed_mean_curve(summaries: list[dict]) -> list[list[float]]:
    """Mean expert-normalised evaluation score over seeds at each evaluation step they share."""
    by_step: dict[int, list[float]] = {}
    for s in summaries:
        for frames, _, score in s["eval_curve"]:
            by_step.setdefault(int(frames), []).append(score)
    return [[f, sum(v) / len(v)] for f, v in sorted(by_step.items()) if len(v) == len(summaries)]


def score_axes(ax, title: str, *, xlabel: str = "env steps", ylabel: str = "expert-normalised score") -> None:
    """The learning-curve axes of the benchmarks: the expert (1.0) and the 0.9 target as grey lines, labels, legend."""
    ax.axhline(1.0, color="grey", lw=0.8, ls="--")
    ax.axhline(0.9, color="grey", lw=0.5, ls=":")
    ax.set_title(title)
    ax.set_xlabel(xlabel)
    ax.set_ylabel(ylabel)
    ax.legend(fontsize=7)


def policy_update(kind: str, actor, critic, hparams: dict, *, generator: torch.Generator):
    """The recipes' PPO or TRPO update (:func:`torchrl_irl.trainers.builders.make_policy_update`) from a benchmark's
    flat hyper-parameters: each typed group takes the keys it has, the others keep the recipes' defaults."""
    import dataclasses

    from torchrl_irl.config import PolicyConfig, PPOConfig, TRPOConfig
    from torchrl_irl.trainers.builders import make_policy_update

    def typed(cls, **extra):
        names = {f.name for f in dataclasses.fields(cls)}
        return cls(**{k: v for k, v in hparams.items() if k in names}, **extra)

    return make_policy_update(
        typed(PolicyConfig, optimizer=kind), typed(PPOConfig), typed(TRPOConfig), actor, critic, generator=generator
    )
