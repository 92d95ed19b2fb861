"""The adversarial imitation loop shared by GAIL, AIRL and GCL: the only place that knows the order of the steps.

One iteration, data flowing one way::

    collector ──batch──▶ reward_update(batch) ◀── expert demos (held by the update; same frozen ObsNormStats)
                          │   (GAIL/AIRL: discriminator steps on uniform samples; GCL: the cost on D_samp)
                          ▼
              reward_transform relabels the whole batch: ("next","reward") learned, env reward → ("next","env_reward")
                          ▼
                         GAE ──▶ policy update (ClipPPOLoss or TRPOLoss) ──▶ the collector's policy (same module)

The reward model never sees the env reward; the policy optimiser never knows the reward was learned. The
expert's env reward is removed from the demos when the reward update is built, so no step can read it (the
recipe tests poison it with NaN).

This module holds only the loop (:class:`AdversarialTrainer`, its counters :class:`AdversarialState`, the stage
timer); it knows no algorithm's internals. Its parts live where their names say: the lean collector in
:mod:`torchrl_irl.collectors`, the discriminator / PPO / TRPO steps in :mod:`torchrl_irl.trainers.updates`,
GCL's cost step in :mod:`torchrl_irl.trainers.gcl`, and the config-to-object builders in
:mod:`torchrl_irl.trainers.adversarial_recipe`.

Note:
    **Variable horizons.** Under episodes that can *terminate* (Hopper falls, CartPole drops the pole) the sign
    of the learned reward carries an incentive the expert never showed: GAIL's ``−log(1 − D) > 0`` pays for
    every extra step (survival bias), ``log D < 0`` pays for ending early, and a running "standard"
    normalisation flips between the two as its mean moves (Kostrikov et al. 2019, arXiv:1809.02925; imitation's
    "variable horizon" pitfall). :class:`AdversarialTrainer` therefore raises on the first termination it sees
    in a batch unless ``allow_variable_horizon=True`` (the recipes check the demos the same way with
    :func:`check_fixed_horizon`, and expose it as ``allow_variable_horizon=``). The cure is an absorbing state
    after each termination whose reward the discriminator learns like any other (Kostrikov et al.'s remedy): give
    ``LearnedReward`` and ``DiscriminatorUpdate`` the same :class:`~torchrl_irl.rewards.absorbing.AbsorbingState`
    (the recipes do, ``absorbing_state=true``); the update counts its occupancy on every batch before the
    discriminator steps. Time-limit truncations are not terminations: GAE bootstraps through them and AIRL keeps
    ``h(s')``.
"""

from __future__ import annotations

import logging
import math
import time
from collections import defaultdict
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field
from typing import Any

import torch
from tensordict import TensorDictBase
from tqdm import tqdm

from torchrl_irl.devices import check_on_device, to_device
from torchrl_irl.rewards.transform import LearnedReward
from torchrl_irl.trainers.updates import PPOUpdate, TRPOUpdate

logger = logging.getLogger(__name__)

__all__ = ["STAGES", "AdversarialState", "AdversarialTrainer", "StageTimer", "check_fixed_horizon"]

#: Names of the stages of one iteration, in order (the throughput breakdown).
STAGES = ("collect", "discriminator", "relabel", "gae", "policy", "eval", "log_checkpoint")


class StageTimer:
    """Accumulates wall-clock and CPU (process) seconds per named stage (``with timer("gae"): ...``).

    CPU time is what the benchmark reports beside wall time: on a shared machine wall time also counts the
    other processes' turns, process time does not.

    Why not ``torchrl._utils.timeit``: it measures wall time only, keeps its totals in one process-wide class
    registry (two trainers in one process, or a test running several, would add into each other's stages), and is
    private API. This class is per-trainer state with both clocks.
    """

    def __init__(self) -> None:
        self.totals: dict[str, float] = defaultdict(float)
        self.cpu_totals: dict[str, float] = defaultdict(float)
        self.last: dict[str, float] = {}
        self.last_cpu: dict[str, float] = {}
        self._name: str | None = None
        self._t0 = 0.0
        self._c0 = 0.0

    def __call__(self, name: str) -> StageTimer:
        self._name = name
        return self

    def __enter__(self) -> StageTimer:
        self._t0, self._c0 = time.perf_counter(), time.process_time()
        return self

    def __exit__(self, *exc: object) -> None:
        dt, dc = time.perf_counter() - self._t0, time.process_time() - self._c0
        self.totals[self._name] += dt
        self.cpu_totals[self._name] += dc
        self.last[self._name] = dt
        self.last_cpu[self._name] = dc

    def reset(self) -> None:
        for d in (self.totals, self.cpu_totals, self.last, self.last_cpu):
            d.clear()


def check_fixed_horizon(terminated: torch.Tensor, *, where: str, allow_variable_horizon: bool) -> bool:
    """Whether ``terminated`` holds a termination; raise if it does and variable horizons are not allowed.

    Raises:
        ValueError: on a termination with ``allow_variable_horizon=False`` (the survival-bias explanation).
    """
    has = bool(terminated.any())
    if has and not allow_variable_horizon:
        raise ValueError(
            f"{where} holds terminated episodes: this env has a variable horizon. The sign of a learned reward "
            "then acts as a survival incentive the expert never showed (GAIL's -log(1-D) > 0 pays for staying "
            "alive, log D < 0 for dying early, a 'standard' running normalisation switches between them). Set "
            "allow_variable_horizon=true and price the steps after a termination with an absorbing state "
            "(LearnedReward(absorbing=AbsorbingState(horizon)); the recipes' absorbing_state=true does it)."
        )
    return has


@dataclass
class AdversarialState:
    """Counters of an adversarial run (checkpointed)."""

    frames: int = 0
    batches: int = 0
    wall_time_s: float = 0.0
    eval_curve: list = field(default_factory=list)
    stage_seconds: dict = field(default_factory=dict)
    stage_cpu_seconds: dict = field(default_factory=dict)
    saw_termination: bool = False

    def state_dict(self) -> dict[str, Any]:
        return {
            "frames": self.frames,
            "batches": self.batches,
            "wall_time_s": self.wall_time_s,
            "eval_curve": [list(map(float, row)) for row in self.eval_curve],
            "stage_seconds": dict(self.stage_seconds),
            "stage_cpu_seconds": dict(self.stage_cpu_seconds),
            "saw_termination": self.saw_termination,
        }

    def load_state_dict(self, state: dict[str, Any]) -> None:
        self.frames = int(state["frames"])
        self.batches = int(state["batches"])
        self.wall_time_s = float(state["wall_time_s"])
        self.eval_curve = [list(row) for row in state["eval_curve"]]
        self.stage_seconds = dict(state["stage_seconds"])
        self.stage_cpu_seconds = dict(state.get("stage_cpu_seconds", {}))
        self.saw_termination = bool(state["saw_termination"])


class AdversarialTrainer:
    """GAIL / AIRL / GCL training: collect → reward model → relabel → GAE → policy, with logs, evals and checkpoints.

    Args:
        collector: yields TED batches from the current policy (:class:`GymVectorCollector` or a TorchRL
            ``Collector``); iterated until exhausted.

    Keyword Args:
        reward_update: the reward model's step, ``reward_update(batch) -> metrics``, called on each batch before
            it is relabelled: :class:`~torchrl_irl.trainers.updates.DiscriminatorUpdate` (GAIL, AIRL; it holds the
            expert demos), :class:`~torchrl_irl.trainers.gcl.GCLCostUpdate` (GCL), or any callable of that shape.
        reward_transform: :class:`~torchrl_irl.rewards.transform.LearnedReward` applied to each whole batch after
            the discriminator updates.
        value_estimator: e.g. ``torchrl.objectives.value.GAE``, run under ``no_grad`` on the relabelled batch.
        policy_update: :class:`PPOUpdate` or :class:`TRPOUpdate`.
        state: counters (:class:`AdversarialState`), restored by the caller's checkpointer on resume.
        allow_variable_horizon: accept terminations (see the module note); default ``False`` raises on the first.
        eval_fn: ``() -> dict`` of evaluation metrics (deterministic policy, env reward), called every
            ``eval_interval`` frames and after the last batch; its ``"eval/return"`` (and optional
            ``"eval/normalized_score"``) go into ``state.eval_curve``.
        eval_interval: frames between evaluations (``None``: only at the end).
        log_fn: ``(metrics, step) -> None`` called once per batch (TensorBoard).
        checkpoint_fn: ``(frames) -> None`` called after every batch (a ``RunCheckpointer.save``, which applies its
            own interval).
        progress: show a tqdm bar.
        total_frames: for the progress bar.
        on_batch: optional ``(batch, metrics) -> None`` hook, after the policy update (tests, extra logging).
        device: the learner's device (``None``: wherever the batches come). Each batch moves there once, as it
            arrives (a no-op for collectors that deliver on it); on the first batch every part of the loop is
            checked to be there (:func:`~torchrl_irl.devices.check_on_device`, naming a part left behind).
    """

    def __init__(
        self,
        collector: Iterable[TensorDictBase],
        *,
        reward_update: Callable[[TensorDictBase], dict[str, float]],
        reward_transform: LearnedReward,
        value_estimator: Callable[[TensorDictBase], TensorDictBase],
        policy_update: PPOUpdate | TRPOUpdate,
        state: AdversarialState | None = None,
        allow_variable_horizon: bool = False,
        eval_fn: Callable[[], dict[str, float]] | None = None,
        eval_interval: int | None = None,
        log_fn: Callable[[dict[str, float], int], None] | None = None,
        checkpoint_fn: Callable[[int], None] | None = None,
        progress: bool = True,
        total_frames: int | None = None,
        on_batch: Callable[[TensorDictBase, dict[str, float]], None] | None = None,
        device: torch.device | str | None = None,
    ) -> None:
        self.collector = collector
        self.reward_update = reward_update
        self.reward_transform = reward_transform
        self.value_estimator = value_estimator
        self.policy_update = policy_update
        self.state = state if state is not None else AdversarialState()
        self.allow_variable_horizon = bool(allow_variable_horizon)
        self.eval_fn = eval_fn
        self.eval_interval = eval_interval
        self.log_fn = log_fn
        self.checkpoint_fn = checkpoint_fn
        self.progress = progress
        self.total_frames = total_frames
        self.on_batch = on_batch
        self.device = device
        self._device_checked = False
        self.timer = StageTimer()

    def _evaluate(self, metrics: dict[str, float]) -> None:
        if self.eval_fn is None:
            return
        # Evaluation never perturbs training randomness: a run evaluated more or less often (or resumed, with
        # an extra evaluation at the stop) draws the same actions.
        with self.timer("eval"), torch.random.fork_rng(devices=[]):
            res = self.eval_fn()
        metrics.update(res)
        self.state.eval_curve.append(
            [self.state.frames, res.get("eval/return", math.nan), res.get("eval/normalized_score", math.nan)]
        )

    def train(self) -> AdversarialState:
        """Run the loop until the collector is exhausted; return the state (also updated in place)."""
        st, timer = self.state, self.timer
        pbar = tqdm(total=self.total_frames, initial=st.frames, desc="adversarial", disable=not self.progress)
        next_eval = None
        if self.eval_interval:
            next_eval = (st.frames // self.eval_interval + 1) * self.eval_interval
        evaluated_at = None
        base_wall, base_cpu = dict(st.stage_seconds), dict(st.stage_cpu_seconds)  # restored on resume
        timer.reset()
        t_start = time.perf_counter() - st.wall_time_s
        iterator = iter(self.collector)
        push_weights = getattr(self.collector, "update_policy_weights_", None)
        while True:
            t_iter = time.perf_counter()
            with timer("collect"):
                batch = next(iterator, None)
            if batch is None:
                break
            if self.device is not None:
                batch = to_device(batch, self.device)
                if not self._device_checked:
                    self._check_devices(batch)
            n = batch.numel()
            st.frames += n
            st.batches += 1
            metrics: dict[str, float] = {}
            if check_fixed_horizon(
                batch.get(("next", "terminated")),
                where=f"agent batch {st.batches}",
                allow_variable_horizon=self.allow_variable_horizon,
            ):
                st.saw_termination = True
            with timer("discriminator"):
                metrics.update(self.reward_update(batch))
            with timer("relabel"):
                batch = self.reward_transform(batch)
            with timer("gae"), torch.no_grad():
                batch = self.value_estimator(batch)
            with timer("policy"):
                metrics.update(self.policy_update(batch))
                if push_weights is not None:  # TorchRL's weight push: the next batch uses these weights
                    push_weights()
            t_work = time.perf_counter() - t_iter
            metrics.update(self._batch_metrics(batch))
            metrics["perf/env_steps_per_s"] = n / max(t_work, 1e-9)
            metrics["perf/env_steps_per_cpu_s"] = n / max(sum(timer.last_cpu.get(k, 0.0) for k in STAGES[:5]), 1e-9)
            for name in STAGES[:5]:
                metrics[f"perf/{name}_s"] = timer.last.get(name, 0.0)
            if next_eval is not None and st.frames >= next_eval:
                next_eval = (st.frames // self.eval_interval + 1) * self.eval_interval
                self._evaluate(metrics)
                evaluated_at = st.frames
            if self.on_batch is not None:
                self.on_batch(batch, metrics)
            with timer("log_checkpoint"):
                if self.log_fn is not None:
                    self.log_fn(metrics, st.frames)
                st.stage_seconds = {k: base_wall.get(k, 0.0) + timer.totals.get(k, 0.0) for k in STAGES}
                st.stage_cpu_seconds = {k: base_cpu.get(k, 0.0) + timer.cpu_totals.get(k, 0.0) for k in STAGES}
                st.wall_time_s = time.perf_counter() - t_start
                if self.checkpoint_fn is not None:
                    self.checkpoint_fn(st.frames)
            pbar.update(n)
            post = {"D_acc_e": metrics.get("discriminator/expert_accuracy"), "ret": metrics.get("train/episode_return")}
            if "eval/normalized_score" in metrics:
                post["score"] = metrics["eval/normalized_score"]
            pbar.set_postfix({k: f"{v:.2f}" for k, v in post.items() if v is not None})
        if self.eval_fn is not None and evaluated_at != st.frames and st.frames > 0:
            metrics = {}
            self._evaluate(metrics)
            if self.log_fn is not None:
                self.log_fn(metrics, st.frames)
            st.stage_seconds["eval"] = base_wall.get("eval", 0.0) + timer.totals.get("eval", 0.0)
            st.stage_cpu_seconds["eval"] = base_cpu.get("eval", 0.0) + timer.cpu_totals.get("eval", 0.0)
        st.wall_time_s = time.perf_counter() - t_start
        pbar.close()
        return st

    def _check_devices(self, batch: TensorDictBase) -> None:
        parts = {"batch": batch, "reward_transform": self.reward_transform, "value_estimator": self.value_estimator}
        for name in (
            "loss",
            "expert",
            "absorbing",
        ):  # a discriminator / cost update's loss and demos, the policy update's loss
            for owner, value in (("reward_update", self.reward_update), ("policy_update", self.policy_update)):
                if getattr(value, name, None) is not None:
                    parts[f"{owner}.{name}"] = getattr(value, name)
        check_on_device(self.device, **parts)
        self._device_checked = True

    def _batch_metrics(self, batch: TensorDictBase) -> dict[str, float]:
        rt = self.reward_transform
        out = {"reward/learned_mean": float(batch.get(rt.reward_key).mean())}
        if rt.normalize != "none":
            out["reward/raw_running_mean"] = float(rt.reward_mean)
            out["reward/raw_running_std"] = float(rt.reward_var.sqrt())
        env_reward = batch.get(rt.env_reward_key, None)
        if env_reward is not None:
            out["train/env_reward_mean"] = float(env_reward.float().mean())
        done = batch.get(("next", "done")).squeeze(-1)
        ep_reward = batch.get(("next", "episode_reward"), None)
        if ep_reward is not None and done.any():
            out["train/episode_return"] = float(ep_reward.squeeze(-1)[done].mean())
            out["train/episodes"] = float(done.sum())
        return out
