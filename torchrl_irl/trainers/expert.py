"""Training an expert on the env's own reward: TorchRL's SAC (continuous actions) and PPO (discrete) loops.

Both trainers count env frames (:attr:`Trainer.unit`), collect through a TorchRL ``Collector`` built at
``train()`` time for the frames still to go (so a resumed run collects only the rest), and keep their counters in a
plain ``progress`` dict (``frames``, ``updates``, ``wall_time_s``, ``eval_curve``): the checkpoint component the expert
recipe has always written under the name ``progress``, so a run checkpointed before these classes existed resumes
with them. ``eval_curve`` (``[[frames, return], ...]``, every evaluation of the run) is what the export judges
(:mod:`torchrl_irl.expert_quality`); a run checkpointed before it was kept records from which frame it is missing
(``eval_curve_missing_before``), and :func:`expert_eval_curve` fills that part from the run's TensorBoard events.

* :class:`SACStep` is one soft actor-critic gradient step (TorchRL's ``SACLoss``, one Adam step on the sum of its
  three losses, a ``SoftUpdate`` of the target critics). The trainer only calls ``step(batch) -> metrics``: any
  object with that call (a written-out SAC step tested equal to ``SACLoss``) slots in.
* :class:`SACTrainer`: collect, extend the replay buffer, and once ``init_random_frames`` are in, take
  ``int(frames * utd_ratio)`` steps per batch on uniform replay samples.
* :class:`PPOTrainer`: TorchRL's ``ClipPPOLoss`` with GAE recomputed each epoch, minibatch Adam steps with a
  gradient-norm clip, then the collector's policy weights refreshed.
"""

from __future__ import annotations

import logging
import os
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import torch
from tensordict import TensorDictBase
from tensordict.nn import InteractionType, TensorDictModule
from torchrl.collectors import Collector
from torchrl.data import ReplayBuffer
from torchrl.envs import EnvBase
from torchrl.objectives import ClipPPOLoss, SACLoss, SoftUpdate
from torchrl.objectives.value import ValueEstimatorBase
from tqdm import tqdm

from torchrl_irl.modules import TensorActor
from torchrl_irl.trainers.backprop_sac import WrittenOutSAC
from torchrl_irl.trainers.base import Trainer, TrainerHooks, TrainResult

logger = logging.getLogger(__name__)

__all__ = [
    "PPOTrainer",
    "SACStep",
    "SACTrainer",
    "eval_curve_from_events",
    "expert_eval_curve",
    "make_rollout_collector",
    "new_progress",
]

#: What a :class:`SACStep`-like object's call returns (tensors), logged under these names.
SAC_METRICS = ("loss_actor", "loss_qvalue", "alpha", "entropy")


def new_progress() -> dict[str, Any]:
    """The counters of an expert run (the ``progress`` checkpoint component): frames, updates, wall time and the
    evaluation curve ``[[frames, return], ...]``."""
    return {"frames": 0, "updates": 0, "wall_time_s": 0.0, "eval_curve": []}


def eval_curve_from_events(run_dir: str | os.PathLike, tag: str = "eval/return") -> list[list[float]]:
    """``[[step, value], ...]`` of scalar ``tag`` in the TensorBoard events under ``run_dir``: the evaluations a run
    logged, in step order; where a resumed run logged a step twice, the newer events file's value."""
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    by_step: dict[int, float] = {}
    for events in sorted(Path(run_dir).glob("**/events.out.tfevents.*"), key=lambda p: p.stat().st_mtime):
        acc = EventAccumulator(str(events), size_guidance={"scalars": 0})
        acc.Reload()
        if tag in acc.Tags().get("scalars", []):
            by_step.update({int(e.step): float(e.value) for e in acc.Scalars(tag)})
    return [[step, value] for step, value in sorted(by_step.items())]


def expert_eval_curve(progress: dict[str, Any], run_dir: str | os.PathLike | None = None) -> list[list[float]] | None:
    """The run's evaluation curve ``[[frames, return], ...]`` for the export's judgement.

    A run resumed from a checkpoint written before the curve was kept (``progress["eval_curve_missing_before"]``)
    has the evaluations before that frame read back from its TensorBoard events (``eval/return``) in ``run_dir``;
    where they cannot be read the curve is ``None`` (unknown), never a part passed off as the whole.
    """
    curve = [list(row) for row in progress.get("eval_curve", [])]
    missing = progress.get("eval_curve_missing_before")
    if missing is None:
        return curve
    if run_dir is None:
        return None
    try:
        earlier = [row for row in eval_curve_from_events(run_dir) if row[0] <= int(missing)]
    except (ImportError, OSError, ValueError) as err:
        logger.warning(
            "the evaluation curve before frame %d is not recorded and its events unreadable: %s", missing, err
        )
        return None
    logger.info("evaluation curve before frame %d read from the TensorBoard events in %s", missing, run_dir)
    return earlier + [row for row in curve if row[0] > int(missing)]


def make_rollout_collector(
    env: EnvBase,
    policy: Callable,
    *,
    frames_per_batch: int,
    total_frames: int,
    init_random_frames: int | None = None,
    device: torch.device | str = "cpu",
    actions_only: bool = False,
) -> Collector:
    """TorchRL's ``Collector`` sampling ``policy`` (random exploration) in ``env`` for ``total_frames`` frames.

    Off the CPU the policy acts and the batches are stored on ``device``; the env steps on the CPU.

    ``actions_only`` (for learners that read only the actions from the batches, as SAC's replay does): on the CPU, a
    :func:`~torchrl_irl.networks.make_actor` actor is sampled on plain tensors
    (:meth:`~torchrl_irl.modules.TensorActor.sample`: bitwise the actor's own random actions for the same generator
    state) and writes only ``action``, not ``loc``/``scale``/``action_log_prob``: a sixth of the per-step cost of
    the ``ProbabilisticActor`` call. Other policies and devices are used as given.
    """
    device = torch.device(device)
    placement = {} if device.type == "cpu" else {"policy_device": device, "env_device": "cpu", "storing_device": device}
    if actions_only and device.type == "cpu":
        policy = _actions_only(policy)
    return Collector(
        env,
        policy,
        frames_per_batch=frames_per_batch,
        total_frames=total_frames,
        init_random_frames=init_random_frames,
        exploration_type=InteractionType.RANDOM,
        auto_register_policy_transforms=False,
        **placement,
    )


class _SampledAction(torch.nn.Module):
    """``observation -> action`` of a :class:`~torchrl_irl.modules.TensorActor` (random exploration)."""

    def __init__(self, actor: TensorActor) -> None:
        super().__init__()
        self._actor = actor  # not a module: the parameters stay the actor's own (no copy to keep in sync)

    def forward(self, observation: torch.Tensor) -> torch.Tensor:
        return self._actor.sample(observation)[0]


def _actions_only(policy: Callable) -> Callable:
    """``policy`` as a ``TensorDictModule`` writing only ``action`` (sampled on plain tensors), or unchanged (with a
    log line) where :class:`~torchrl_irl.modules.TensorActor` does not cover it."""
    try:
        actor = TensorActor(policy)
    except TypeError as err:
        logger.info("actions_only: the collector calls the policy itself (%s).", err)
        return policy
    return TensorDictModule(_SampledAction(actor), in_keys=[actor.in_key], out_keys=["action"])


class SACStep:
    """One SAC gradient step: ``loss_actor + loss_qvalue + loss_alpha`` of TorchRL's ``SACLoss``, Adam, soft update.

    With ``fast_path`` the same step runs written out on plain tensors
    (:class:`~torchrl_irl.trainers.backprop_sac.WrittenOutSAC`: the same objective, parameters, optimiser state and
    target networks, tested equal to ``SACLoss`` on whole updates, so checkpoints are the same either way); where
    its structure or the torch/torchrl versions are not the checked ones it logs why and steps ``SACLoss``. The
    written-out step is built at the first call, after a resumed run's checkpoint has been restored.

    Args:
        loss: ``SACLoss`` (mean reduction) with its value estimator made.
        optimizer: over ``loss.parameters()``.
        target_update: the loss's ``SoftUpdate``.

    Keyword Args:
        fast_path: step the written-out SAC where it applies.
    """

    def __init__(
        self, loss: SACLoss, optimizer: torch.optim.Optimizer, target_update: SoftUpdate, *, fast_path: bool = False
    ) -> None:
        self.loss, self.optimizer, self.target_update = loss, optimizer, target_update
        self.fast_path = fast_path
        self._fast: WrittenOutSAC | None = None
        self._checked = not fast_path

    def _written_out(self) -> WrittenOutSAC | None:
        if not self._checked:
            self._checked = True
            reason = WrittenOutSAC.unsupported(self.loss, self.optimizer, self.target_update)
            if reason is None:
                self._fast = WrittenOutSAC(self.loss, self.optimizer, self.target_update)
            else:
                logger.info("sac_fast_path: the written-out SAC step is off (%s); stepping SACLoss.", reason)
        return self._fast

    def sample_step(self, replay: ReplayBuffer) -> dict[str, torch.Tensor]:
        """One step on a batch sampled from ``replay``: ``self(replay.sample())``, where the written-out step reads the
        sampled rows straight from the storage's tensors
        (:meth:`~torchrl_irl.trainers.backprop_sac.WrittenOutSAC.replay_tensors`: the same rows, no TensorDict)."""
        fast = self._written_out()
        data = fast.replay_tensors(replay) if fast is not None else None
        if data is None:
            return self(replay.sample())
        out = fast.step_tensors(data)
        return {k: out[k] for k in SAC_METRICS}

    def __call__(self, batch: TensorDictBase) -> dict[str, torch.Tensor]:
        """One step on ``batch``; returns the loss's ``loss_actor``, ``loss_qvalue``, ``alpha``, ``entropy``."""
        fast = self._written_out()
        if fast is not None:
            out = fast.step(batch)
            return {k: out[k] for k in SAC_METRICS}
        out = self.loss(batch)
        total = out["loss_actor"] + out["loss_qvalue"] + out["loss_alpha"]
        self.optimizer.zero_grad(set_to_none=True)
        total.backward()
        self.optimizer.step()
        self.target_update.step()
        return {k: out[k] for k in SAC_METRICS}


class _FramesTrainer(Trainer):
    """The loop both expert trainers share: collect the remaining frames batch by batch, update, hooks."""

    unit = "frames"
    desc = "expert"

    def __init__(
        self,
        make_collector: Callable[..., Collector],
        *,
        total_frames: int,
        progress: dict[str, Any] | None = None,
        hooks: TrainerHooks | None = None,
    ) -> None:
        super().__init__(hooks=hooks)
        if total_frames < 1:
            raise ValueError(f"total_frames: expected >= 1, got {total_frames}.")
        self.make_collector, self.total_frames = make_collector, total_frames
        self.progress = progress if progress is not None else new_progress()

    # the counters live in ``progress`` (the checkpoint component); the base class's state mirrors them
    def state_dict(self) -> dict[str, Any]:
        return dict(self.progress)

    def load_state_dict(self, state: dict[str, Any]) -> None:
        self.progress.update(state)
        self._sync()

    def _sync(self) -> None:
        if "eval_curve" not in self.progress:  # restored from a checkpoint written before the curve was kept
            self.progress["eval_curve"] = []
            if self.progress["frames"] > 0:
                self.progress["eval_curve_missing_before"] = int(self.progress["frames"])
        self.state.step = int(self.progress["frames"])
        self.state.wall_time_s = float(self.progress.get("wall_time_s", 0.0))
        self._clock = time.perf_counter() - self.state.wall_time_s  # the clock goes on from the stored wall time

    def collector_kwargs(self, frames_done: int) -> dict[str, Any]:
        return {}

    def evaluate(self, metrics: dict[str, float] | None = None) -> dict[str, float]:
        res = super().evaluate(metrics)
        if "eval/return" in res:  # in ``progress`` before the checkpoint hook saves it
            self.progress["eval_curve"].append([int(self.progress["frames"]), float(res["eval/return"])])
        return res

    def update(self, batch: TensorDictBase, collector: Collector) -> dict[str, float]:  # pragma: no cover
        raise NotImplementedError

    def train(self) -> TrainResult:
        """Collect and learn from ``progress["frames"]`` to ``total_frames``; the hooks run after every batch."""
        self._sync()  # ``progress`` may have been restored in place since construction
        prog, st = self.progress, self.state
        remaining = self.total_frames - prog["frames"]
        pbar = tqdm(total=self.total_frames, initial=prog["frames"], desc=self.desc, disable=not self.hooks.progress)
        if remaining > 0:
            collector = self.make_collector(total_frames=remaining, **self.collector_kwargs(prog["frames"]))
            for batch in collector:
                before = prog["frames"]
                n = batch.numel()
                prog["frames"] += n
                st.step = prog["frames"]
                pbar.update(n)
                metrics: dict[str, float] = {}
                done = batch["next", "done"].squeeze(-1)
                if done.any():
                    metrics["train/episode_return"] = batch["next", "episode_reward"][done].mean().item()
                metrics.update(self.update(batch, collector))
                stop = self.end_step(before, metrics)
                if "eval/return" in metrics:
                    pbar.set_postfix(eval=f"{metrics['eval/return']:.0f}")
                    logger.info("frames=%d eval return %.1f", prog["frames"], metrics["eval/return"])
                if stop:
                    break
            collector.shutdown()
        pbar.close()
        self._evaluated_at = st.step  # the caller evaluates (or exports) the final policy itself
        result = self.finish(updates=prog["updates"])
        prog["wall_time_s"] = result.wall_time_s
        return result

    def end_step(self, previous_step: int, metrics: dict[str, float]) -> bool:
        # the wall time is in ``progress`` before the checkpoint hook saves it
        self.progress["wall_time_s"] = time.perf_counter() - self._clock
        return super().end_step(previous_step, metrics)


class SACTrainer(_FramesTrainer):
    """Soft actor-critic on the env's reward: collect, store, then ``utd_ratio`` SAC steps per collected frame.

    Args:
        make_collector: ``make_collector(total_frames=..., init_random_frames=...)`` builds the collector for the
            frames still to go (e.g. :func:`make_rollout_collector` with the env and actor bound).
        replay_buffer: stores every collected frame; samples the SAC minibatches.
        sac_step: ``sac_step(batch) -> {loss_actor, loss_qvalue, alpha, entropy}`` (a :class:`SACStep`, whose
            ``sample_step(replay)`` is used where it has one).

    Keyword Args:
        total_frames: env frames of the whole run.
        init_random_frames: frames acted uniformly at random (and stored) before the first update.
        utd_ratio: SAC steps per collected frame (``int(batch_frames * utd_ratio)`` per batch).
        progress: the counters dict (see :func:`new_progress`), checkpointed by the caller as ``progress``.
        hooks: evaluation (every ``eval_interval`` frames), logging and checkpoints.
    """

    desc = "sac"

    def __init__(
        self,
        make_collector: Callable[..., Collector],
        replay_buffer: ReplayBuffer,
        sac_step: Callable[[TensorDictBase], dict[str, torch.Tensor]],
        *,
        total_frames: int,
        init_random_frames: int = 0,
        utd_ratio: float = 1.0,
        progress: dict[str, Any] | None = None,
        hooks: TrainerHooks | None = None,
    ) -> None:
        super().__init__(make_collector, total_frames=total_frames, progress=progress, hooks=hooks)
        if utd_ratio <= 0:
            raise ValueError(f"utd_ratio: expected > 0 SAC steps per frame, got {utd_ratio}.")
        self.replay_buffer, self.sac_step = replay_buffer, sac_step
        self.init_random_frames, self.utd_ratio = init_random_frames, utd_ratio

    def collector_kwargs(self, frames_done: int) -> dict[str, Any]:
        return {"init_random_frames": max(0, self.init_random_frames - frames_done)}

    def update(self, batch: TensorDictBase, collector: Collector) -> dict[str, float]:
        self.replay_buffer.extend(batch.reshape(-1))
        if self.progress["frames"] < self.init_random_frames:
            return {}
        out: dict[str, torch.Tensor] = {}
        sample_step = getattr(self.sac_step, "sample_step", None)  # SACStep: samples the replay itself
        for _ in range(int(batch.numel() * self.utd_ratio)):
            out = sample_step(self.replay_buffer) if sample_step else self.sac_step(self.replay_buffer.sample())
            self.progress["updates"] += 1
        return {k: v.item() for k, v in out.items()}


class PPOTrainer(_FramesTrainer):
    """PPO on the env's reward (discrete actions): GAE each epoch, clipped minibatch Adam steps, fresh weights.

    Args:
        make_collector: ``make_collector(total_frames=...)`` builds the collector for the frames still to go.
        loss: TorchRL's ``ClipPPOLoss`` (its ``loss_objective + loss_critic + loss_entropy`` is minimised).
        optimizer: over ``loss.parameters()``.
        advantage: TorchRL's GAE over the loss's critic (recomputed before every epoch).

    Keyword Args:
        total_frames: env frames of the whole run.
        epochs: passes over each batch.
        minibatch_size: rows per gradient step.
        max_grad_norm: gradient-norm clip.
        progress, hooks: as :class:`SACTrainer`.
    """

    desc = "ppo"

    def __init__(
        self,
        make_collector: Callable[..., Collector],
        loss: ClipPPOLoss,
        optimizer: torch.optim.Optimizer,
        advantage: ValueEstimatorBase,
        *,
        total_frames: int,
        epochs: int = 10,
        minibatch_size: int = 64,
        max_grad_norm: float = 0.5,
        progress: dict[str, Any] | None = None,
        hooks: TrainerHooks | None = None,
    ) -> None:
        super().__init__(make_collector, total_frames=total_frames, progress=progress, hooks=hooks)
        self.loss, self.optimizer, self.advantage = loss, optimizer, advantage
        self.epochs, self.minibatch_size, self.max_grad_norm = epochs, minibatch_size, max_grad_norm

    def update(self, batch: TensorDictBase, collector: Collector) -> dict[str, float]:
        out: dict[str, torch.Tensor] = {}
        for _ in range(self.epochs):
            with torch.no_grad():
                self.advantage(batch)
            flat = batch.reshape(-1)
            for idx in torch.randperm(flat.numel()).split(self.minibatch_size):
                out = self.loss(flat[idx])
                total = out["loss_objective"] + out["loss_critic"] + out["loss_entropy"]
                self.optimizer.zero_grad(set_to_none=True)
                total.backward()
                torch.nn.utils.clip_grad_norm_(self.loss.parameters(), self.max_grad_norm)
                self.optimizer.step()
                self.progress["updates"] += 1
        collector.update_policy_weights_()
        keys = ("loss_objective", "loss_critic", "loss_entropy", "entropy")
        return {k: out[k].item() for k in keys if k in out.keys()}
