"""Experts: policy weights, demonstrations and metadata, one folder per env id (``<root>/<env-id>/``).

``load_expert("HalfCheetah-v5")`` rebuilds the TorchRL policy from the stored architecture and weights; it
acts on raw ``observation`` in the env from :func:`torchrl_irl.envs.make_env`. Experts are trained by the expert
recipe (``torchrl-irl expert``, or ``python recipes/expert/train.py`` in a checkout); the metadata records how
(command, seed, frames, versions, wall time) and how well (deterministic mean ± std return, random-policy return
for normalised scores).

Two roots are read, the user's first (:func:`expert_roots`):

1. the user's experts, :func:`assets_dir`: ``$TORCHRL_IRL_ASSETS``, else the platform's user data directory
   (``$XDG_DATA_HOME/torchrl_irl/experts``, by default ``~/.local/share/torchrl_irl/experts``; macOS
   ``~/Library/Application Support/torchrl_irl/experts``; Windows ``%LOCALAPPDATA%\\torchrl_irl\\experts``).
   The expert recipe exports here, never into the installed package;
2. the shipped experts, :func:`shipped_assets_dir`: ``torchrl_irl/_experts`` in an installed wheel,
   ``assets/experts`` in a source checkout.

An expert the user trained for an env id therefore takes the place of the shipped one (retrain, and every recipe
uses the new expert); the loaders log which folder they read. An explicit ``root=`` reads that root only.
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
from torchrl_irl.config import ConfigError
from torchrl_irl.data.demos import (
    check_scoring_returns,
    collect_demos,
    episode_returns,
    load_demo_spec,
    load_demos,
    save_demos,
    terminated_episode_lengths,
)
from torchrl_irl.data.keys import METADATA_FILE
from torchrl_irl.data.validate import DemoValidationError, spec_summary
from torchrl_irl.envs import make_env
from torchrl_irl.eval import evaluate
from torchrl_irl.expert_quality import judge_expert, log_expert_caveat
from torchrl_irl.expert_roots import (  # torch-free, for the fast pre-check; re-exported here
    INSTALLED_EXPERTS,
    assets_dir,
    expert_dir,
    expert_roots,
    package_dir,
    same_path,
    shipped_assets_dir,
)
from torchrl_irl.integrity import read_json, verify_manifest, write_manifest
from torchrl_irl.networks import make_actor

logger = logging.getLogger(__name__)

WEIGHTS_FILE = "policy.pt"

DEMOS_DIR = "demos"


__all__ = [
    "assets_dir",
    "available_experts",
    "expert_dir",
    "expert_roots",
    "export_expert",
    "load_demo_source",
    "load_expert",
    "load_expert_demos",
    "load_metadata",
    "resolve_export_root",
    "shipped_assets_dir",
]


def available_experts(root: str | os.PathLike | None = None) -> list[str]:
    """The env ids with an expert under ``root``, else under any of :func:`expert_roots` (sorted, no repeats)."""
    found: set[str] = set()
    for base in expert_roots(root):
        if base.is_dir():
            found.update(
                _read_metadata(d / METADATA_FILE)["env_id"] for d in base.iterdir() if (d / METADATA_FILE).exists()
            )
    return sorted(found)


def _describe(folder: Path) -> str:
    """``"the user's expert at <folder>"`` / ``"the shipped expert at <folder>"`` / ``"the expert at <folder>"``."""
    if same_path(folder.parent, shipped_assets_dir()):
        return f"the shipped expert at {folder}"
    if same_path(folder.parent, assets_dir()):
        shadowed = shipped_assets_dir() / folder.name
        note = f", in place of the shipped one at {shadowed}" if (shadowed / METADATA_FILE).exists() else ""
        return f"the user's expert at {folder}{note}"
    return f"the expert at {folder}"


def _restore_hint(folder: Path) -> str:
    if same_path(folder.parent, shipped_assets_dir()):
        return f"Restore {folder} (checkout: git checkout assets/; installed: reinstall torchrl_irl)"
    return f"Restore {folder}"


def _read_metadata(path: Path) -> dict[str, Any]:
    meta = read_json(path, what="expert metadata", fix=f"{_restore_hint(path.parent)} or re-export the expert.")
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
    """The metadata of the expert for ``env_id`` under ``root`` (default: the first of :func:`expert_roots`
    holding one), as a dict.

    Keys: ``expert_return_mean`` / ``expert_return_std`` (deterministic episodes) and ``random_return_mean``
    (the 1 and 0 of :func:`~torchrl_irl.eval.normalized_score`), ``demo_episodes``, ``demo_transitions``,
    ``demo_return_mean``, ``demo_terminated_episodes`` and ``demo_terminated_lengths`` (demo episodes that end in a
    termination, e.g. a fall; experts exported before they were recorded lack them), ``spec`` (observation / action
    specs), ``arch``, ``algo``, ``seed``, ``frames``,
    ``command`` (reproduces the expert), ``versions``, ``wall_time_s``; the judgement of the expert
    (:func:`~torchrl_irl.expert_quality.judge_expert`): ``eval_curve``, ``convergence`` (had its evaluation curve
    flattened), ``reference`` (a published return, its source, the expert's fraction of it) and
    ``judgement_warnings``.

    ``scoring=True`` (what the recipes ask, since they score runs against it) also refuses an expert no better than
    random (``expert_return_mean <= random_return_mean``), up front rather than at a run's first evaluation, and
    logs when the scores will be normalised to an expert that had not converged, is far below its reference, or
    whose convergence is unknown (:func:`~torchrl_irl.expert_quality.expert_caveat`).

    Raises:
        FileNotFoundError: no expert for ``env_id`` under the roots (the message lists those there and the fix).
        ValueError: with ``scoring``, an expert whose return does not exceed the random return.

    Examples:
        >>> meta = load_metadata("Pendulum-v1")
        >>> meta["expert_return_mean"] > meta["random_return_mean"], meta["spec"]["action_shape"]
        (True, [1])
    """
    path = _locate(env_id, root) / METADATA_FILE
    meta = _read_metadata(path)
    if scoring:
        check_scoring_returns(meta, str(path), fix=f"train it longer (torchrl-irl expert env={env_id} ...).")
        log_expert_caveat(meta, str(path))
    return meta


def _locate(env_id: str, root: str | os.PathLike | None) -> Path:
    """:func:`expert_dir`, or FileNotFoundError naming the roots searched, the experts they hold and the fixes."""
    folder = expert_dir(env_id, root)
    if not (folder / METADATA_FILE).exists():
        unknown = _unknown_env_id(env_id)
        searched = " and ".join(str(r) for r in expert_roots(root))
        raise FileNotFoundError(
            f"{unknown}env={env_id!r}: no expert in {searched} (no {folder.name}/{METADATA_FILE}). Experts there: "
            f"{available_experts(root)} (another root: demo_root=... or $TORCHRL_IRL_ASSETS). Train one with: "
            f"torchrl-irl expert env={env_id} (python recipes/expert/train.py in a checkout; it exports to "
            f"{assets_dir()}); for your own demonstrations without an expert use demo_path=<dir> (README 'Your own "
            "demonstrations')."
        )
    return folder


def _build_actor(meta: dict[str, Any], env) -> ProbabilisticActor:
    arch = meta["arch"]
    obs_dim = int(meta["spec"]["observation_shape"][-1])
    return make_actor(env.action_spec, obs_dim, hidden_sizes=tuple(arch["hidden_sizes"]), in_key=arch["in_key"])


def load_expert(env_id: str, *, root: str | os.PathLike | None = None, env=None) -> ProbabilisticActor:
    """The expert policy for ``env_id`` (a TorchRL ``ProbabilisticActor``, eval mode, no grads).

    Read from ``root``, else from the first of :func:`expert_roots` holding one (the user's before the shipped);
    the folder read is logged. Its ``integrity.json`` is checked before the weights are loaded (pickle-free).
    Act deterministically with ``set_exploration_type(ExplorationType.DETERMINISTIC)``.

    Raises:
        FileNotFoundError: no expert for ``env_id``.
        ValueError: the env's specs differ from the ones the expert was trained on.
    """
    folder = _locate(env_id, root)
    meta = load_metadata(env_id, folder.parent)
    env = env if env is not None else make_env(env_id)
    have = spec_summary(env)
    for key in ("observation_shape", "action_shape", "discrete"):
        if have[key] != meta["spec"][key]:
            raise ValueError(
                f"expert for {env_id!r}: env spec {key} is {have[key]}, the expert was trained with "
                f"{meta['spec'][key]}. Make the env with torchrl_irl.envs.make_env({env_id!r})."
            )
    actor = _build_actor(meta, env)
    verify_manifest(
        folder,
        ignore=(DEMOS_DIR,),
        fix=f"{_restore_hint(folder)} or re-export it with torchrl-irl expert env={env_id}.",
    )
    state = torch.load(folder / WEIGHTS_FILE, map_location="cpu", weights_only=True)
    actor.load_state_dict(state)
    actor.eval().requires_grad_(False)
    logger.info("expert policy for %s: %s", env_id, _describe(folder))
    return actor


def load_expert_demos(env_id: str, *, root: str | os.PathLike | None = None):
    """The expert's demonstrations for ``env_id`` (validated flat TED TensorDict).

    Read from ``root``, else from the first of :func:`expert_roots` holding an expert for ``env_id`` (the user's
    before the shipped); the folder read is logged. The env id and spec stored with the demos (``demo_spec.json``)
    must be ``env_id``'s and the expert's; their ``integrity.json`` is checked.
    """
    expert = _locate(env_id, root)  # clear error if there is none
    meta = load_metadata(env_id, expert.parent)
    folder = expert / DEMOS_DIR
    if meta.get("env_id") != env_id:
        raise DemoValidationError(
            f"{folder.parent / METADATA_FILE}: records env {meta.get('env_id')!r}, found under {env_id!r}. "
            f"Use the expert of {env_id!r} (torchrl-irl expert env={env_id})."
        )
    demos = load_demos(folder, env_id=env_id, spec=meta.get("spec"))
    logger.info("expert demonstrations for %s: %s", env_id, _describe(expert))
    return demos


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


def resolve_export_root(export_dir: str | os.PathLike | None = None) -> Path:
    """Where :func:`export_expert` writes: ``export_dir``, else the user's :func:`assets_dir`.

    Raises:
        ValueError: ``export_dir`` lies inside the installed package (a reinstall would replace it); the expert
            recipe asks before it trains.
    """
    root = Path(export_dir) if export_dir is not None and str(export_dir) != "" else assets_dir()
    package = package_dir()
    if (package / INSTALLED_EXPERTS).is_dir() and root.resolve().is_relative_to(package.resolve()):
        raise ValueError(
            f"export_dir={root}: inside the installed package {package}, which a reinstall replaces. Leave "
            f"export_dir unset (the user's experts, {assets_dir()}) or name a directory of your own."
        )
    return root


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
    eval_curve: list[list[float]] | None = None,
) -> dict[str, Any]:
    """Evaluate ``actor``, collect demos, and write weights + demos + metadata for ``env_id``.

    Why 12 parameters: it forwards the typed settings of one choice to the builder that uses them, by keyword.

    ``eval_curve`` (the training run's evaluations, ``[[frames, return], ...]``; ``None``: not recorded) is judged
    with the final evaluation (:func:`~torchrl_irl.expert_quality.judge_expert`: flattened or not, beside a
    published reference) and stored in the metadata; each concern is logged as a warning.

    Written to ``<export_dir>/<env-id>/``, by default under the user's :func:`assets_dir` (read before the shipped
    experts). An installed package's own folder is refused: it belongs to the installation.

    Raises:
        ValueError: ``export_dir`` lies inside the installed package.
    """
    out = resolve_export_root(export_dir) / env_id.replace("/", "_")
    out.mkdir(parents=True, exist_ok=True)
    env = make_env(env_id, seed=seed + 20_000)
    res = evaluate(actor, env, num_episodes=eval_episodes, seed=seed + 20_000)
    rnd = evaluate(None, env, num_episodes=eval_episodes, seed=seed + 30_000)
    demos = collect_demos(actor, make_env(env_id), num_demo_episodes, seed=seed + 40_000)
    spec = spec_summary(env)
    save_demos(demos, out / DEMOS_DIR, spec={"env_id": env_id, **spec})
    demo_ret = episode_returns(demos)
    falls = terminated_episode_lengths(demos)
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
        "demo_terminated_episodes": int(falls.numel()),
        "demo_terminated_lengths": falls.tolist(),
        "eval_curve": [[int(f), float(r)] for f, r, *_ in eval_curve] if eval_curve is not None else None,
        **judge_expert(env_id, res.mean_return, rnd.mean_return, eval_curve),
    }
    for concern in meta["judgement_warnings"]:
        logger.warning("exported expert %s: %s", env_id, concern)
    if falls.numel():
        logger.warning(
            "exported expert %s: %d of its %d demo episodes terminate (after %s steps): a learner with an absorbing "
            "state (GAIL, AIRL, DAC, GCL) sees terminations among the expert's own steps and can learn to end "
            "episodes early; train the expert longer for demos that do not terminate.",
            env_id,
            falls.numel(),
            meta["demo_episodes"],
            ", ".join(map(str, falls.tolist())),
        )
    if meta["convergence"]["flattened"] is None:
        logger.warning(
            "exported expert %s: whether its evaluation curve had flattened is unknown (%s); scores normalised to it "
            "say so. For a judged expert, train with at least %d evaluations (a larger total_frames or a smaller "
            "eval_interval).",
            env_id,
            meta["convergence"]["reason"],
            meta["convergence"]["window"] + 1,
        )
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
