"""Experts shipped in ``assets/experts/<env-id>/``: policy weights, demonstrations and metadata.

``load_expert("HalfCheetah-v5")`` rebuilds the TorchRL policy from the stored architecture and weights; it
acts on raw ``observation`` in the env from :func:`torchrl_irl.envs.make_env`. Experts are trained by
``recipes/expert/train.py``; the metadata records how (command, seed, frames, versions, wall time) and how
well (deterministic mean ± std return, random-policy return for normalised scores).
"""

from __future__ import annotations

import json
import logging
import os
import platform
import tempfile
from pathlib import Path
from typing import Any

import torch
from torchrl.modules import ProbabilisticActor

from torchrl_irl.cli import check_env_id
from torchrl_irl.config_schema import ConfigError
from torchrl_irl.data.demos import (
    check_scoring_returns,
    collect_demos,
    episode_returns,
    load_demo_spec,
    load_demos,
    save_demos,
)
from torchrl_irl.data.keys import METADATA_FILE
from torchrl_irl.data.validate import DemoValidationError, spec_summary
from torchrl_irl.envs import make_env
from torchrl_irl.eval import evaluate
from torchrl_irl.integrity import read_json, verify_manifest, write_manifest
from torchrl_irl.networks import make_actor

logger = logging.getLogger(__name__)

WEIGHTS_FILE = "policy.pt"

DEMOS_DIR = "demos"

__all__ = [
    "assets_dir",
    "available_experts",
    "expert_dir",
    "export_expert",
    "load_expert",
    "load_demo_source",
    "load_expert_demos",
    "load_metadata",
]


def assets_dir() -> Path:
    """``$TORCHRL_IRL_ASSETS`` or the repository's ``assets/experts``."""
    env = os.environ.get("TORCHRL_IRL_ASSETS")
    if env:
        return Path(env)
    return Path(__file__).resolve().parents[2] / "assets" / "experts"


def expert_dir(env_id: str, root: str | os.PathLike | None = None) -> Path:
    return Path(root or assets_dir()) / env_id.replace("/", "_")


def available_experts(root: str | os.PathLike | None = None) -> list[str]:
    base = Path(root or assets_dir())
    if not base.exists():
        return []
    return sorted(_read_metadata(d / METADATA_FILE)["env_id"] for d in base.iterdir() if (d / METADATA_FILE).exists())


def _read_metadata(path: Path) -> dict[str, Any]:
    meta = read_json(path, what="expert metadata", fix="Restore it (git checkout assets/) or re-export the expert.")
    if not isinstance(meta, dict) or "env_id" not in meta:
        raise ValueError(f"expert metadata {path}: expected a JSON object with 'env_id', got {type(meta).__name__}.")
    return meta


def _unknown_env_id(env_id: str) -> str:
    """``"<why gymnasium does not know env_id>. "`` or ``""`` (a missing expert of a real env is another fix)."""
    try:
        check_env_id(env_id)
    except ConfigError as err:
        return f"{err} "
    return ""


def load_metadata(env_id: str, root: str | os.PathLike | None = None, *, scoring: bool = False) -> dict[str, Any]:
    """The metadata of the expert for ``env_id`` under ``root`` (default :func:`assets_dir`), as a dict.

    Keys: ``expert_return_mean`` / ``expert_return_std`` (deterministic episodes) and ``random_return_mean``
    (the 1 and 0 of :func:`~torchrl_irl.eval.normalized_score`), ``demo_episodes``, ``demo_transitions``,
    ``demo_return_mean``, ``spec`` (observation / action specs), ``arch``, ``algo``, ``seed``, ``frames``,
    ``command`` (reproduces the expert), ``versions``, ``wall_time_s``.

    ``scoring=True`` (what the recipes ask, since they score runs against it) also refuses an expert no better than
    random (``expert_return_mean <= random_return_mean``), up front rather than at a run's first evaluation.

    Raises:
        FileNotFoundError: no expert for ``env_id`` under ``root`` (the message lists those there and the fix).
        ValueError: with ``scoring``, an expert whose return does not exceed the random return.

    Examples:
        >>> meta = load_metadata("Pendulum-v1")
        >>> meta["expert_return_mean"] > meta["random_return_mean"], meta["spec"]["action_shape"]
        (True, [1])
    """
    path = expert_dir(env_id, root) / METADATA_FILE
    if not path.exists():
        unknown = _unknown_env_id(env_id)
        raise FileNotFoundError(
            f"{unknown}env={env_id!r}: no shipped expert at {path.parent}. Experts in "
            f"{Path(root or assets_dir())}: {available_experts(root)} (another root: demo_root=... or "
            f"$TORCHRL_IRL_ASSETS). Train one with: python recipes/expert/train.py env={env_id} (it exports to "
            "that root); for your own demonstrations without an expert use demo_path=<dir> (README 'Your own "
            "demonstrations')."
        )
    meta = _read_metadata(path)
    if scoring:
        check_scoring_returns(
            meta, str(path), fix=f"train it longer (python recipes/expert/train.py env={env_id} ...)."
        )
    return meta


def _build_actor(meta: dict[str, Any], env) -> ProbabilisticActor:
    arch = meta["arch"]
    obs_dim = int(meta["spec"]["observation_shape"][-1])
    return make_actor(env.action_spec, obs_dim, hidden_sizes=tuple(arch["hidden_sizes"]), in_key=arch["in_key"])


def load_expert(env_id: str, *, root: str | os.PathLike | None = None, env=None) -> ProbabilisticActor:
    """The shipped expert policy for ``env_id`` (a TorchRL ``ProbabilisticActor``, eval mode, no grads).

    Act deterministically with ``set_exploration_type(ExplorationType.DETERMINISTIC)``.

    Raises:
        FileNotFoundError: no expert is shipped for ``env_id``.
        ValueError: the env's specs differ from the ones the expert was trained on.
    """
    meta = load_metadata(env_id, root)
    env = env if env is not None else make_env(env_id)
    have = spec_summary(env)
    for key in ("observation_shape", "action_shape", "discrete"):
        if have[key] != meta["spec"][key]:
            raise ValueError(
                f"expert for {env_id!r}: env spec {key} is {have[key]}, the expert was trained with "
                f"{meta['spec'][key]}. Make the env with torchrl_irl.envs.make_env({env_id!r})."
            )
    actor = _build_actor(meta, env)
    folder = expert_dir(env_id, root)
    verify_manifest(
        folder,
        ignore=(DEMOS_DIR,),
        fix=f"Restore {folder} (shipped: git checkout assets/) or re-export with recipes/expert/train.py env={env_id}.",
    )
    state = torch.load(folder / WEIGHTS_FILE, map_location="cpu", weights_only=True)
    actor.load_state_dict(state)
    actor.eval().requires_grad_(False)
    return actor


def load_expert_demos(env_id: str, *, root: str | os.PathLike | None = None):
    """The shipped demonstrations for ``env_id`` (validated flat TED TensorDict).

    The env id and spec stored with the demos (``demo_spec.json``) must be ``env_id``'s and the expert's.
    """
    meta = load_metadata(env_id, root)  # clear error if nothing is shipped
    folder = expert_dir(env_id, root) / DEMOS_DIR
    if meta.get("env_id") != env_id:
        raise DemoValidationError(
            f"{folder.parent / METADATA_FILE}: records env {meta.get('env_id')!r}, found under {env_id!r}. "
            f"Use the expert of {env_id!r} (python recipes/expert/train.py env={env_id})."
        )
    return load_demos(folder, env_id=env_id, spec=meta.get("spec"))


def load_demo_source(
    env_id: str, *, demo_path: str | os.PathLike | None = None, root: str | os.PathLike | None = None
) -> tuple[Any, dict[str, Any] | None]:
    """The demonstrations a recipe trains on and the returns that score them: ``(demos, metadata or None)``.

    Without ``demo_path``: the shipped expert's demos and metadata under ``root`` (:func:`assets_dir`). With
    ``demo_path``: a user's own directory in the layout of :mod:`torchrl_irl.data.demos` (``data/`` from
    :func:`~torchrl_irl.data.save_demos`, optional ``metadata.json`` with ``expert_return_mean`` and
    ``random_return_mean``). The metadata is ``None`` when that file is absent: recipes then report the raw
    return, since an expert-normalised score needs the returns that score 1 and 0.

    Raises:
        FileNotFoundError: no demos at ``demo_path`` (or no shipped expert for ``env_id``).
        ValueError: ``metadata.json`` lacks a return or its expert return does not exceed the random return, or
            ``demo_spec.json`` names another env.
    """
    if demo_path is None:
        return load_expert_demos(env_id, root=root), load_metadata(env_id, root, scoring=True)
    path = Path(demo_path)
    demos = load_demos(path)
    spec = load_demo_spec(path)
    if spec is not None and spec.get("env_id") not in (None, env_id):
        raise ValueError(
            f"demo_path={str(path)!r}: demo_spec.json says these demos come from env {spec['env_id']!r}, the run "
            f"uses env={env_id!r}. Pass env={spec['env_id']} or demos of this env."
        )
    meta_file = path / METADATA_FILE
    if not meta_file.exists():
        logger.warning(
            "demo_path=%s has no %s: scores are reported as raw returns (an expert-normalised score needs "
            "expert_return_mean and random_return_mean).",
            path,
            METADATA_FILE,
        )
        return demos, None
    meta = json.loads(meta_file.read_text())
    missing = [k for k in ("expert_return_mean", "random_return_mean") if k not in meta]
    if missing:
        raise ValueError(
            f"{meta_file}: keys {missing} missing; expected expert_return_mean and random_return_mean (the returns "
            "that score 1 and 0), or remove the file to report raw returns."
        )
    check_scoring_returns(meta, str(meta_file), fix="fix or remove metadata.json.")
    return demos, meta


def _versions() -> dict[str, str]:
    import gymnasium
    import mujoco
    import tensordict
    import torchrl

    out = {
        "torch": torch.__version__,
        "torchrl": torchrl.__version__,
        "tensordict": tensordict.__version__,
        "gymnasium": gymnasium.__version__,
        "mujoco": mujoco.__version__,
        "python": platform.python_version(),
    }
    try:
        from importlib.metadata import PackageNotFoundError, version

        out["dm_control"] = version("dm-control")
    except PackageNotFoundError:
        pass
    return out


def export_expert(
    env_id: str,
    actor: ProbabilisticActor,
    *,
    arch: dict[str, Any],
    export_dir: str | os.PathLike | None = None,
    seed: int,
    frames: int,
    wall_time_s: float,
    command: str,
    algo: str,
    eval_episodes: int = 10,
    num_demo_episodes: int = 25,
) -> dict[str, Any]:
    """Evaluate ``actor``, collect demos, and write weights + demos + metadata for ``env_id``."""
    out = expert_dir(env_id, export_dir)
    out.mkdir(parents=True, exist_ok=True)
    env = make_env(env_id, seed=seed + 20_000)
    res = evaluate(actor, env, num_episodes=eval_episodes, seed=seed + 20_000)
    rnd = evaluate(None, env, num_episodes=eval_episodes, seed=seed + 30_000)
    demos = collect_demos(actor, make_env(env_id), num_demo_episodes, seed=seed + 40_000)
    spec = spec_summary(env)
    save_demos(demos, out / DEMOS_DIR, spec={"env_id": env_id, **spec})
    demo_ret = episode_returns(demos)
    fd, tmp = tempfile.mkstemp(dir=out, prefix=".policy.")
    os.close(fd)
    torch.save(actor.state_dict(), tmp)
    os.replace(tmp, out / WEIGHTS_FILE)
    meta = {
        "env_id": env_id,
        "algo": algo,
        "arch": arch,
        "spec": spec,
        "seed": seed,
        "frames": frames,
        "wall_time_s": round(wall_time_s, 1),
        "command": command,
        "versions": _versions(),
        "expert_return_mean": res.mean_return,
        "expert_return_std": res.std_return,
        "expert_eval_episodes": eval_episodes,
        "random_return_mean": rnd.mean_return,
        "random_return_std": rnd.std_return,
        "demo_episodes": int(demo_ret.numel()),
        "demo_transitions": int(demos.shape[0]),
        "demo_return_mean": float(demo_ret.mean()),
        "demo_return_std": float(demo_ret.std(unbiased=False)),
    }
    fd, tmp = tempfile.mkstemp(dir=out, prefix=".metadata.")
    with os.fdopen(fd, "w") as f:
        json.dump(meta, f, indent=2)
    os.replace(tmp, out / METADATA_FILE)
    write_manifest(out, ignore=(DEMOS_DIR,))  # demos/ has its own
    logger.info(
        "exported expert %s: return %.1f ± %.1f (random %.1f)", env_id, res.mean_return, res.std_return, rnd.mean_return
    )
    if not res.mean_return > rnd.mean_return:
        logger.warning(
            "exported expert %s scores %.1f, no better than random (%.1f): the recipes refuse it until it is "
            "trained longer.",
            env_id,
            res.mean_return,
            rnd.mean_return,
        )
    return meta
