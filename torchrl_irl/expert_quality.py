"""Judging an expert: had its evaluation curve flattened, and how does it compare with a published reference?

Every expert-normalised score divides by the expert's return, so an expert stopped while still improving, or far
below what the same algorithm is known to reach on the task, makes every score look better than it is. The expert
recipe records both judgements in the exported ``metadata.json`` (:func:`judge_expert`); the loaders and the
scores say when they normalise to an expert that had not flattened or is far below its reference
(:func:`expert_caveat`).

**The flattening rule** (:func:`curve_flattened`), on the training run's deterministic evaluations
``[(frames, return), ...]`` rescaled so that the random policy is 0 and the best evaluation is 1: the curve has
flattened when

1. each of the last ``window`` evaluations (default 3) is within ``tolerance`` (default 0.05) of the best, and
2. the best of those last ``window`` exceeds the best before them by at most ``tolerance``

(no fall from the best, no new best by more than 5% in the last three evaluations). Fewer than ``window + 1``
evaluations: unknown. A curve that is not recorded (experts exported before the curve was kept): unknown.

**The references** (:data:`REFERENCE_RETURNS`): published returns of a trained agent on the task, each with its
source; ``fraction`` is ``(R_expert - R_random) / (R_reference - R_random)`` with the expert's own random-policy
return, and an expert below :data:`FAR_BELOW` of its reference is "far below". The MuJoCo numbers were measured on
gymnasium's ``-v3`` bodies (the same reward terms as ``-v5``; ``measured_on`` says which), with SAC after 1M env
steps, one seed, deterministic evaluation: a yardstick, not a bound.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Sequence
from dataclasses import asdict, dataclass
from typing import Any

logger = logging.getLogger(__name__)

__all__ = [
    "FAR_BELOW",
    "FLAT_TOLERANCE",
    "FLAT_WINDOW",
    "REFERENCE_RETURNS",
    "Reference",
    "curve_flattened",
    "expert_caveat",
    "judge_expert",
    "log_expert_caveat",
]

#: the flattening rule's defaults: the last 3 evaluations, 5% of the random-to-best span
FLAT_WINDOW = 3
FLAT_TOLERANCE = 0.05
#: an expert whose return is below this fraction of its reference's (both measured from random) is far below it
FAR_BELOW = 0.8

_ZOO = (
    "rl-baselines3-zoo benchmark.md (DLR-RM/rl-baselines3-zoo, commit 0088472), 'Performance of trained agents': "
    "{algo} {env}, {steps} env steps, deterministic policy"
)
_RAD = (
    "Laskin et al. 2020, Reinforcement Learning with Augmented Data (arXiv:2004.14990), Table 1, 'State SAC' "
    "column, 500k env steps"
)


@dataclass(frozen=True)
class Reference:
    """A published return on an env: what, where it was measured, and the source to check it against."""

    return_mean: float
    algo: str
    measured_on: str
    steps: int | None
    source: str


def _zoo(value: float, algo: str, env: str, steps: int) -> Reference:
    return Reference(value, algo, env, steps, _ZOO.format(algo=algo.upper(), env=env, steps=f"{steps:,}"))


#: env id -> a published return of a trained agent there (only numbers with a source to check).
REFERENCE_RETURNS: dict[str, Reference] = {
    "Pendulum-v1": _zoo(-156.995, "sac", "Pendulum-v1", 20_000),
    "CartPole-v1": _zoo(500.0, "ppo", "CartPole-v1", 100_000),
    "HalfCheetah-v5": _zoo(9535.451, "sac", "HalfCheetah-v3", 1_000_000),
    "Hopper-v5": _zoo(2325.547, "sac", "Hopper-v3", 1_000_000),
    "Walker2d-v5": _zoo(3863.203, "sac", "Walker2d-v3", 1_000_000),
    "Ant-v5": _zoo(4615.791, "sac", "Ant-v3", 1_000_000),
    "Swimmer-v5": _zoo(345.568, "sac", "Swimmer-v3", 1_000_000),
    "InvertedPendulum-v5": Reference(
        1000.0,
        "the env's maximum",
        "InvertedPendulum-v5",
        None,
        "gymnasium InvertedPendulum-v5 documentation: reward +1 per step, episodes truncated at 1000 steps",
    ),
    "dm_control/cheetah-run": Reference(795.0, "sac", "dm_control cheetah-run (states)", 500_000, _RAD),
    "dm_control/ball_in_cup-catch": Reference(974.0, "sac", "dm_control ball_in_cup-catch (states)", 500_000, _RAD),
}


def _rule(window: int, tolerance: float) -> str:
    return (
        f"flattened: each of the last {window} evaluations within {tolerance:g} of the best and no new best by more "
        f"than {tolerance:g} in them (returns rescaled: random 0, best evaluation 1)"
    )


def curve_flattened(
    curve: Sequence[Sequence[float]] | None,
    random_return: float,
    *,
    window: int = FLAT_WINDOW,
    tolerance: float = FLAT_TOLERANCE,
) -> dict[str, Any]:
    """Whether an evaluation curve had flattened by its end (the module docstring's rule).

    Args:
        curve: ``[(frames, return), ...]`` in training order (extra columns are ignored), or ``None``.
        random_return: the random policy's return (the rescaled 0).

    Keyword Args:
        window: how many of the last evaluations must sit at the best.
        tolerance: on the rescaled returns.

    Returns:
        ``{"flattened": True | False | None, "rule", "reason", "evaluations", ...}``; ``None`` means unknown.

    Examples:
        >>> curve_flattened([(1, 10.0), (2, 97.0), (3, 99.0), (4, 100.0), (5, 98.0)], 0.0)["flattened"]
        True
        >>> curve_flattened([(1, 10.0), (2, 40.0), (3, 70.0), (4, 100.0)], 0.0)["flattened"]
        False
    """
    if window < 1 or not 0 <= tolerance < 1:
        raise ValueError(f"window={window}, tolerance={tolerance}: expected window >= 1 and 0 <= tolerance < 1.")
    out: dict[str, Any] = {"rule": _rule(window, tolerance), "window": window, "tolerance": tolerance}
    if curve is None:
        return {**out, "flattened": None, "evaluations": 0, "reason": "no evaluation curve recorded"}
    points = [(int(row[0]), float(row[1])) for row in curve if not math.isnan(float(row[1]))]
    out["evaluations"] = len(points)
    if len(points) < window + 1:
        return {
            **out,
            "flattened": None,
            "reason": f"{len(points)} evaluations recorded; the rule needs at least {window + 1}",
        }
    returns = [r for _, r in points]
    best = max(returns)
    best_at = points[returns.index(best)][0]
    out.update(best_return=best, best_at_frames=best_at, last_frames=points[-1][0], last_return=returns[-1])
    span = best - random_return
    if span <= 0:
        return {**out, "flattened": False, "reason": f"no evaluation above the random return {random_return:.1f}"}
    scaled = [(r - random_return) / span for r in returns]
    last, before = scaled[-window:], scaled[:-window]
    drop = 1.0 - min(last)
    gain = max(last) - max(before)
    out.update(last_below_best=round(drop, 4), last_gain=round(gain, 4))
    if drop > tolerance:
        reason = f"an evaluation of the last {window} is {drop:.2f} below the best (at {best_at} frames)"
    elif gain > tolerance:
        reason = f"the last {window} evaluations raised the best by {gain:.2f}: still improving"
    else:
        reason = f"the last {window} evaluations are within {tolerance:g} of the best and add at most {gain:.2f}"
    return {**out, "flattened": drop <= tolerance and gain <= tolerance, "reason": reason}


def judge_expert(
    env_id: str,
    expert_return: float,
    random_return: float,
    curve: Sequence[Sequence[float]] | None,
) -> dict[str, Any]:
    """The metadata fields that judge an expert: ``convergence`` (:func:`curve_flattened`) and ``reference``.

    ``reference`` is ``None`` where :data:`REFERENCE_RETURNS` has no entry for ``env_id``; otherwise the published
    number with its source and ``fraction`` (the expert's return from random, over the reference's). Every
    judgement that should worry a user of the expert is a line of ``judgement_warnings`` (empty when none).

    Examples:
        >>> j = judge_expert("Pendulum-v1", -160.0, -1200.0, None)
        >>> j["convergence"]["flattened"], round(j["reference"]["fraction"], 2)
        (None, 1.0)
    """
    convergence = curve_flattened(curve, random_return)
    ref = REFERENCE_RETURNS.get(env_id)
    reference = None
    if ref is not None:
        denom = ref.return_mean - random_return
        fraction = (expert_return - random_return) / denom if denom > 0 else None
        reference = {**asdict(ref), "fraction": fraction, "far_below": fraction is not None and fraction < FAR_BELOW}
    warnings = []
    if convergence["flattened"] is False:
        warnings.append(f"its evaluation curve had not flattened ({convergence['reason']})")
    if reference is not None and reference["far_below"]:
        warnings.append(
            f"its return {expert_return:.1f} is {reference['fraction']:.2f} of the published {ref.algo.upper()} "
            f"reference {ref.return_mean:g} on {ref.measured_on} (from random; below {FAR_BELOW:g}: {ref.source})"
        )
    return {"convergence": convergence, "reference": reference, "judgement_warnings": warnings}


def _concerns(meta: dict[str, Any]) -> tuple[list[str], str | None]:
    """(the judgement's warnings, why convergence is unknown or ``None``) from an expert's metadata."""
    env = meta.get("env_id", "the env")
    if "convergence" in meta:
        convergence, warnings = meta["convergence"], list(meta.get("judgement_warnings") or [])
    else:  # exported before the judgement existed: the reference alone
        judged = judge_expert(env, meta["expert_return_mean"], meta.get("random_return_mean", 0.0), None)
        convergence, warnings = judged["convergence"], judged["judgement_warnings"]
        convergence["reason"] = "its metadata records no evaluation curve"
    unknown = convergence.get("reason") if convergence.get("flattened") is None else None
    return warnings, unknown


def expert_caveat(meta: dict[str, Any] | None) -> str | None:
    """What a score normalised to this expert should say about it, from its metadata (``None``: nothing to say).

    The judgement's warnings (a curve that had not flattened, a return far below the reference) and, where the
    metadata records no curve or too short a one, "convergence is unknown". Metadata exported before the judgement
    existed is judged here against the reference alone.

    Examples:
        >>> expert_caveat({"env_id": "Pendulum-v1", "expert_return_mean": -160.0, "random_return_mean": -1200.0})
        'normalised to the expert of Pendulum-v1, whose convergence is unknown (its metadata records no evaluation curve)'
    """
    if meta is None or "expert_return_mean" not in meta:
        return None
    warnings, unknown = _concerns(meta)
    # each warning reads "its ...": after "whose" the possessive is already said
    parts = [w.removeprefix("its ") for w in warnings] + ([f"convergence is unknown ({unknown})"] if unknown else [])
    return (
        f"normalised to the expert of {meta.get('env_id', 'the env')}, whose " + "; whose ".join(parts)
        if parts
        else None
    )


def log_expert_caveat(meta: dict[str, Any] | None, where: str) -> str | None:
    """Log :func:`expert_caveat` (a warning for a judgement's concern, info for an unknown) and return it."""
    caveat = expert_caveat(meta)
    if caveat is not None:
        warnings, _ = _concerns(meta)
        logger.log(logging.WARNING if warnings else logging.INFO, "%s: scores are %s.", where, caveat)
    return caveat
