"""The first and last steps every recipe shares, from typed config groups: the run's device, threads and seeds;
the demonstrations (loaded, selected, validated, their env reward dropped, one frozen observation normaliser); the
final evaluation's fields of ``summary.json``.

Each builder takes the typed group it reads (:class:`~torchrl_irl.config.RunConfig`,
:class:`~torchrl_irl.config.DataConfig`) and the values the recipe has already made, never a recipe's whole config,
so that ``recipes/<algo>/train.py`` shows each step in one line and keeps the steps that make it that algorithm.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass
from typing import Any

import torch
from tensordict import TensorDictBase
from torchrl.envs import EnvBase

from torchrl_irl.config import DataConfig, RunConfig
from torchrl_irl.data import load_demo_source, select_episodes, subsample, validate_demos
from torchrl_irl.data.validate import time_limit
from torchrl_irl.devices import cpu_only_device, resolve_device, to_device
from torchrl_irl.envs import ObsNormStats, make_env
from torchrl_irl.eval import RAW_RETURN_NOTE, EvalResult, score_from_metadata
from torchrl_irl.expert_quality import expert_caveat
from torchrl_irl.trainers.common import seed_everything

logger = logging.getLogger(__name__)

__all__ = ["Demos", "final_scores", "load_demos", "prepare_demos", "start_run"]


def start_run(run: RunConfig, seed: int, *, cpu_only: str | None = None) -> torch.device:
    """The learner's device (``run.device``; the envs step on the CPU), ``run.num_threads`` torch threads, and
    Python's, NumPy's and torch's generators seeded with ``seed``, in that order.

    ``cpu_only``: the recipe whose learner runs on the CPU only, named in the error a GPU device gets
    (:func:`~torchrl_irl.devices.cpu_only_device`).
    """
    device = resolve_device(run.device) if cpu_only is None else cpu_only_device(run.device, who=cpu_only)
    torch.set_num_threads(run.num_threads)
    seed_everything(seed)
    return device


def prepare_demos(
    demos: TensorDictBase,
    env_id: str,
    probe_env: EnvBase,
    *,
    batch_size: int,
    subsampled: bool = False,
    batch_key: str = "demo_batch_size",
) -> tuple[TensorDictBase, ObsNormStats]:
    """Validate ``demos`` against the env, drop their env reward (an IRL learner never reads it), and fit the
    frozen observation normaliser the agent's env and the demos share; ``observation_norm`` is written in place.
    """
    limit = time_limit(env_id)
    demos = validate_demos(
        demos,
        env=probe_env,
        source=f"{env_id} demos",
        batch_size=batch_size,
        batch_key=batch_key,
        max_episode_steps=limit,
        complete_episodes=not subsampled,  # a subsample of a set validated whole at load may drop the last step
    )
    demos = demos.exclude(("next", "reward"))
    obs_norm = ObsNormStats.from_observations(demos["observation"])
    obs_norm.apply(demos)  # observation_norm, root and next: the same statistics as the agent's env
    return demos, obs_norm


@dataclass
class Demos:
    """What :func:`load_demos` gives a recipe.

    Attributes:
        transitions: the training rows: validated, env reward dropped, ``observation_norm`` written, on the device.
        episodes: the selected episodes, whole (before ``subsample_every``; where the expert's absorbing fraction
            is counted), on the CPU.
        obs_norm: the frozen observation normaliser fitted on ``transitions`` (on the CPU, as the envs).
        meta: the expert's metadata (the returns that score 1 and 0), or ``None`` for demos without it.
        probe_env: an env of the run's id (its specs build the networks).
    """

    transitions: TensorDictBase
    episodes: TensorDictBase
    obs_norm: ObsNormStats
    meta: dict[str, Any] | None
    probe_env: EnvBase


def load_demos(
    data: DataConfig,
    env_id: str,
    seed: int,
    *,
    batch_size: int,
    batch_key: str = "discriminator_batch_size",
    device: torch.device | str | None = None,
) -> Demos:
    """The first ``data.num_demos`` episodes of the demo source (``data.demo_path``, else the shipped expert under
    ``data.demo_root``), every ``data.subsample_every``-th row of them (drawn with a generator seeded ``seed``),
    prepared by :func:`prepare_demos` (``batch_size``: the largest batch drawn from them, the recipe's key
    ``batch_key``, named when the demos hold fewer transitions) and moved to ``device``.
    """
    all_demos, meta = load_demo_source(env_id, demo_path=data.demo_path, root=data.demo_root)
    episodes = select_episodes(all_demos, data.num_demos)
    demos = subsample(episodes, data.subsample_every, generator=torch.Generator().manual_seed(seed))
    probe_env = make_env(env_id)
    subsampled = data.subsample_every > 1
    demos, obs_norm = prepare_demos(
        demos, env_id, probe_env, batch_size=batch_size, subsampled=subsampled, batch_key=batch_key
    )
    demos = to_device(demos, device)  # once, validated and normalised on the CPU (obs_norm stays there, as the envs)
    return Demos(demos, episodes, obs_norm, meta, probe_env)


def final_scores(final: EvalResult, meta: dict[str, Any] | None, episodes: int) -> dict[str, Any]:
    """The final evaluation's ``summary.json`` fields: return (mean, std, episodes), the expert-normalised score
    (``None`` without the expert's metadata, and then ``score_note`` says why), whether that expert had converged
    (``expert_note``) and the expert's and random returns that define the score."""
    score = score_from_metadata(final.mean_return, meta)
    return {
        "final_eval_return": final.mean_return,
        "final_eval_return_std": final.std_return,
        "final_eval_episodes": episodes,
        "normalized_score": score,
        **({"score_note": RAW_RETURN_NOTE} if score is None else {}),
        "expert_note": expert_caveat(meta),  # an expert that had not converged, or unknown
        "expert_return_mean": meta["expert_return_mean"] if meta is not None else None,
        "random_return_mean": meta["random_return_mean"] if meta is not None else None,
    }
