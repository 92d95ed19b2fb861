"""The one trainer protocol every algorithm's loop follows.

A trainer is built from parts (collector or dataset, updates, evaluator, logger, checkpointer), never from a
recipe config; ``train()`` runs the loop and returns a :class:`TrainResult`; ``state_dict()`` /
``load_state_dict()`` hold its counters and curves for resume (the parts keep their own states, checkpointed beside
it). Evaluation, logging and checkpoints are the same hooks everywhere (:class:`TrainerHooks`):

* ``evaluate() -> metrics`` is called every ``eval_interval`` steps (multiples of it, so a resumed run evaluates
  at the same steps) and after the last step, in a forked RNG (evaluating never moves training randomness); its
  ``eval/return`` and ``eval/normalized_score`` go into ``eval_curve`` as ``[step, return, score]`` with an integer
  step;
* ``log(metrics, step)`` once per step (TensorBoard);
* ``checkpoint(step)`` after every step (a ``RunCheckpointer.save``, which applies its own interval);
* ``callbacks``: objects with any of ``on_step(trainer, step, metrics)``, ``on_eval(trainer, step, metrics)``,
  ``on_checkpoint(trainer, step)`` (stop rules, extra logging, tests); a callback's ``on_step`` returning ``True``
  asks the loop to stop after this step.

What a "step" counts is the trainer's own unit (env frames for on-policy and off-policy loops, gradient steps for
BC, rounds for DAgger, iterations for GPS and MaxEnt), named by :attr:`Trainer.unit`.
"""

from __future__ import annotations

import logging
import math
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

import torch

logger = logging.getLogger(__name__)

__all__ = ["TrainResult", "Trainer", "TrainerHooks", "TrainerState"]


@dataclass
class TrainerState:
    """Counters every trainer keeps (checkpointed); subclasses add their own fields."""

    step: int = 0
    wall_time_s: float = 0.0
    eval_curve: list = field(default_factory=list)  # [step (int), return, normalised score]

    def state_dict(self) -> dict[str, Any]:
        out = {}
        for name in self.__dataclass_fields__:
            value = getattr(self, name)
            out[name] = [list(row) for row in value] if name == "eval_curve" else value
        return out

    def load_state_dict(self, state: dict[str, Any]) -> None:
        for name in self.__dataclass_fields__:
            if name in state:
                setattr(self, name, state[name])
        self.step = int(self.step)
        self.eval_curve = [[int(row[0]), *map(float, row[1:])] for row in self.eval_curve]


@dataclass
class TrainResult:
    """What ``train()`` returns: the final counters, the evaluation curve and the last evaluation's metrics."""

    unit: str
    steps: int
    wall_time_s: float
    eval_curve: list
    final_metrics: dict[str, float] = field(default_factory=dict)
    stopped_early: str | None = None  # the reason, when a callback stopped the run
    extras: dict[str, Any] = field(default_factory=dict)


@dataclass
class TrainerHooks:
    """Evaluation, logging and checkpoint hooks, the same for every trainer (see the module docstring)."""

    evaluate: Callable[[], dict[str, float]] | None = None
    eval_interval: int | None = None
    log: Callable[[dict[str, float], int], None] | None = None
    checkpoint: Callable[[int], Any] | None = None
    callbacks: Sequence[Any] = ()
    progress: bool = True


def _number(value: Any) -> float:
    """A curve entry: ``None`` (no score without the expert's metadata) is NaN."""
    return math.nan if value is None else float(value)


class Trainer:
    """Base of every algorithm's loop: hooks, schedule, state and result (subclasses write :meth:`train`).

    Keyword Args:
        hooks: :class:`TrainerHooks` (evaluation, logging, checkpoints, callbacks, progress bar).
        state: the trainer's counters (restored in place by the caller's checkpointer on resume).
    """

    unit = "frames"

    def __init__(self, *, hooks: TrainerHooks | None = None, state: TrainerState | None = None) -> None:
        self.hooks = hooks or TrainerHooks()
        self.state = state if state is not None else TrainerState()
        self._evaluated_at: int | None = None
        self._clock = time.perf_counter() - self.state.wall_time_s
        self._stop_reason: str | None = None

    # -- the protocol ---------------------------------------------------------------------------------------------
    def train(self) -> TrainResult:  # pragma: no cover - abstract
        raise NotImplementedError

    def state_dict(self) -> dict[str, Any]:
        return self.state.state_dict()

    def load_state_dict(self, state: dict[str, Any]) -> None:
        self.state.load_state_dict(state)
        self._clock = time.perf_counter() - self.state.wall_time_s
        # a run checkpointed right after an evaluation (its last step, a graceful stop there) is not evaluated
        # again by finish(): the resumed curve equals the uninterrupted one
        curve = self.state.eval_curve
        self._evaluated_at = int(curve[-1][0]) if curve and int(curve[-1][0]) == self.state.step else None

    # -- shared machinery for subclasses ---------------------------------------------------------------------------
    def next_eval_after(self, step: int) -> int | None:
        """The first scheduled evaluation step after ``step`` (multiples of ``eval_interval``)."""
        interval = self.hooks.eval_interval
        return None if not interval or self.hooks.evaluate is None else (step // interval + 1) * interval

    def evaluate(self, metrics: dict[str, float] | None = None) -> dict[str, float]:
        """Run the evaluation hook now (forked RNG), record it in the curve, tell the callbacks."""
        if self.hooks.evaluate is None:
            return {}
        with torch.random.fork_rng(devices=[]):
            res = dict(self.hooks.evaluate())
        st = self.state
        ret, score = _number(res.get("eval/return")), _number(res.get("eval/normalized_score"))
        st.eval_curve.append([int(st.step), ret, score])
        shown = "" if math.isnan(score) else f", normalised score {score:.3f}"
        logger.info("%s %d: evaluation return %.1f%s", self.unit, st.step, ret, shown)  # with or without a bar
        self._evaluated_at = st.step
        if metrics is not None:
            metrics.update(res)
        for cb in self.hooks.callbacks:
            if hasattr(cb, "on_eval"):
                cb.on_eval(self, st.step, res)
        return res

    def end_step(self, previous_step: int, metrics: dict[str, float]) -> bool:
        """After one step of the loop: evaluate if one fell due, log, checkpoint, callbacks. True: stop now."""
        st = self.state
        due = self.next_eval_after(previous_step)
        if due is not None and st.step >= due:
            self.evaluate(metrics)
        stop = False
        for cb in self.hooks.callbacks:
            if hasattr(cb, "on_step") and cb.on_step(self, st.step, metrics):
                stop = True
                self._stop_reason = getattr(cb, "reason", type(cb).__name__)
        if self.hooks.log is not None:
            self.hooks.log(metrics, st.step)
        st.wall_time_s = time.perf_counter() - self._clock
        if self.hooks.checkpoint is not None:
            self.hooks.checkpoint(st.step)
            for cb in self.hooks.callbacks:
                if hasattr(cb, "on_checkpoint"):
                    cb.on_checkpoint(self, st.step)
        return stop

    def finish(self, **extras: Any) -> TrainResult:
        """The final evaluation (unless the last step had one), the wall time, and the result."""
        st = self.state
        final: dict[str, float] = {}
        if self.hooks.evaluate is not None and self._evaluated_at != st.step and st.step > 0:
            self.evaluate(final)
            if self.hooks.log is not None:
                self.hooks.log(final, st.step)
        elif st.eval_curve:
            _, ret, score = st.eval_curve[-1]
            final = {"eval/return": ret, "eval/normalized_score": score}
        st.wall_time_s = time.perf_counter() - self._clock
        return TrainResult(
            unit=self.unit,
            steps=int(st.step),
            wall_time_s=st.wall_time_s,
            eval_curve=[list(r) for r in st.eval_curve],
            final_metrics=final,
            stopped_early=self._stop_reason,
            extras=extras,
        )
