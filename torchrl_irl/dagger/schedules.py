"""Mixing schedules β_i for DAgger's blended policy ``π_i = β_i π* + (1 − β_i) π̂_i``.

Ross, Gordon & Bagnell (2011), "A Reduction of Imitation Learning and Structured Prediction to No-Regret Online
Learning", arXiv:1011.0686, Algorithm 3.1. Round ``i`` counts from 1 (the first round that collects data). The
paper's guarantee needs the average β to vanish, ``(1/N) Σ β_i → 0``; it suggests ``β_i = p^(i−1)`` and notes
that ``β_1 = 1, β_i = 0 for i > 1`` (the expert drives the first round only) works best in practice.

=================================  ======================================================================
schedule                           β_i
=================================  ======================================================================
:class:`ConstantSchedule`          ``β``
:class:`LinearSchedule`            ``start + (end − start)·(i − 1)/(num_rounds − 1)``, then ``end``
:class:`ExponentialSchedule`       ``p^(i − 1)``
:class:`ExpertFirstSchedule`       ``1`` in round 1, then ``then(i − 1)`` (default 0)
=================================  ======================================================================
"""

from __future__ import annotations

import math
from numbers import Real

__all__ = [
    "SCHEDULES",
    "BetaSchedule",
    "ConstantSchedule",
    "ExpertFirstSchedule",
    "ExponentialSchedule",
    "LinearSchedule",
    "make_schedule",
]


def check_probability(value: object, name: str) -> float:
    if isinstance(value, bool) or not isinstance(value, Real):
        raise TypeError(f"{name}: expected a number in [0, 1], got {type(value).__name__} {value!r}.")
    value = float(value)
    if math.isnan(value) or not 0.0 <= value <= 1.0:
        raise ValueError(f"{name}: expected a probability in [0, 1], got {value}. Fix: pass a value in [0, 1].")
    return value


def _check_round(round_index: object) -> int:
    if isinstance(round_index, bool) or not isinstance(round_index, int):
        raise TypeError(f"round_index: expected an int >= 1, got {type(round_index).__name__} {round_index!r}.")
    if round_index < 1:
        raise ValueError(
            f"round_index: expected >= 1 (DAgger counts rounds from 1, Ross et al. 2011), got {round_index}."
        )
    return round_index


class BetaSchedule:
    """Base class: ``schedule(i)`` is the probability β_i that the expert acts at a step of round ``i >= 1``."""

    def __call__(self, round_index: int) -> float:
        return self.beta(_check_round(round_index))

    def beta(self, round_index: int) -> float:  # pragma: no cover - abstract
        raise NotImplementedError

    def values(self, num_rounds: int) -> list[float]:
        """``[β_1, ..., β_num_rounds]``."""
        if isinstance(num_rounds, bool) or not isinstance(num_rounds, int) or num_rounds < 0:
            raise ValueError(f"num_rounds: expected an int >= 0, got {num_rounds!r}.")
        return [self(i) for i in range(1, num_rounds + 1)]


class ConstantSchedule(BetaSchedule):
    """β_i = ``beta`` in every round (``beta=0``: pure DAgger on the learner's own states).

    Examples:
        >>> ConstantSchedule(0.5).values(3)
        [0.5, 0.5, 0.5]
    """

    def __init__(self, beta: float) -> None:
        self.beta_value = check_probability(beta, "beta")

    def beta(self, round_index: int) -> float:
        return self.beta_value

    def __repr__(self) -> str:
        return f"ConstantSchedule(beta={self.beta_value})"


class LinearSchedule(BetaSchedule):
    """Linear ramp-down from ``start`` (round 1) to ``end`` (round ``num_rounds``), then ``end``.

    Examples:
        >>> LinearSchedule(1.0, 0.0, num_rounds=5).values(6)
        [1.0, 0.75, 0.5, 0.25, 0.0, 0.0]
    """

    def __init__(self, start: float = 1.0, end: float = 0.0, *, num_rounds: int) -> None:
        self.start = check_probability(start, "start")
        self.end = check_probability(end, "end")
        if self.end > self.start:
            raise ValueError(
                f"LinearSchedule: expected a ramp-down (end <= start), got start={self.start}, end={self.end}. "
                "DAgger needs β to shrink so that the learner's own states dominate; swap them or use "
                "ConstantSchedule."
            )
        if isinstance(num_rounds, bool) or not isinstance(num_rounds, int) or num_rounds < 2:
            raise ValueError(
                f"num_rounds: a linear ramp needs an int >= 2 rounds, got {num_rounds!r}. "
                "Use ConstantSchedule(start) for a single round."
            )
        self.num_rounds = num_rounds

    def beta(self, round_index: int) -> float:
        frac = min(round_index - 1, self.num_rounds - 1) / (self.num_rounds - 1)
        return self.start + (self.end - self.start) * frac

    def __repr__(self) -> str:
        return f"LinearSchedule(start={self.start}, end={self.end}, num_rounds={self.num_rounds})"


class ExponentialSchedule(BetaSchedule):
    """β_i = p^(i−1) (Ross et al. 2011, §3): 1 in round 1, decaying geometrically.

    Examples:
        >>> ExponentialSchedule(0.5).values(4)
        [1.0, 0.5, 0.25, 0.125]
    """

    def __init__(self, p: float) -> None:
        self.p = check_probability(p, "p")

    def beta(self, round_index: int) -> float:
        return self.p ** (round_index - 1)

    def __repr__(self) -> str:
        return f"ExponentialSchedule(p={self.p})"


class ExpertFirstSchedule(BetaSchedule):
    """Expert-only first round: β_1 = 1, then β_i = ``then(i − 1)`` (default ``0``, the paper's I(i = 1)).

    Examples:
        >>> ExpertFirstSchedule().values(3)
        [1.0, 0.0, 0.0]
        >>> ExpertFirstSchedule(then=ConstantSchedule(0.3)).values(3)
        [1.0, 0.3, 0.3]
    """

    def __init__(self, then: BetaSchedule | None = None) -> None:
        if then is not None and not isinstance(then, BetaSchedule):
            raise TypeError(f"then: expected a BetaSchedule or None, got {type(then).__name__}.")
        self.then = then if then is not None else ConstantSchedule(0.0)

    def beta(self, round_index: int) -> float:
        return 1.0 if round_index == 1 else self.then(round_index - 1)

    def __repr__(self) -> str:
        return f"ExpertFirstSchedule(then={self.then!r})"


SCHEDULES = ("constant", "linear", "exponential", "expert_first")


def make_schedule(
    name: str,
    *,
    beta: float | None = None,
    start: float | None = None,
    end: float | None = None,
    num_rounds: int | None = None,
    p: float | None = None,
) -> BetaSchedule:
    """Build a schedule from config fields (``beta_schedule=``, ``beta=``, ``beta_start=``, ...).

    ``constant`` reads ``beta``; ``linear`` reads ``start``, ``end`` (defaults 1, 0) and ``num_rounds``;
    ``exponential`` reads ``p``; ``expert_first`` reads nothing. A field the schedule does not read is an
    error (it would be silently ignored otherwise).

    Raises:
        ValueError: unknown name, a missing or an unused field, or an invalid value.
    """
    given = {"beta": beta, "start": start, "end": end, "num_rounds": num_rounds, "p": p}
    reads = {
        "constant": {"beta"},
        "linear": {"start", "end", "num_rounds"},
        "exponential": {"p"},
        "expert_first": set(),
    }
    if name not in reads:
        raise ValueError(f"beta_schedule: expected one of {SCHEDULES}, got {name!r}.")
    unused = sorted(k for k, v in given.items() if v is not None and k not in reads[name])
    if unused:
        raise ValueError(
            f"beta_schedule={name!r} does not read {unused}; set them to null or pick the schedule that uses them "
            f"({ {k: sorted(v) for k, v in reads.items()} })."
        )
    if name == "constant":
        if beta is None:
            raise ValueError("beta_schedule='constant' needs beta (a probability in [0, 1]), got None.")
        return ConstantSchedule(beta)
    if name == "linear":
        if num_rounds is None:
            raise ValueError("beta_schedule='linear' needs num_rounds (the ramp length, >= 2), got None.")
        return LinearSchedule(1.0 if start is None else start, 0.0 if end is None else end, num_rounds=num_rounds)
    if name == "exponential":
        if p is None:
            raise ValueError("beta_schedule='exponential' needs p (β_i = p^(i-1), p in [0, 1]), got None.")
        return ExponentialSchedule(p)
    return ExpertFirstSchedule()
