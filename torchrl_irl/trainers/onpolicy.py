"""The plain on-policy loop the TRPO and reward-transfer recipes share: collect → (relabel) → GAE → policy update,
with evaluation on the env's true reward, TensorBoard scalars, progress bar and checkpoints.

The reward a policy is trained on is the recipe's business (``relabel``: the env's own, a learned one, a soft
MaxEnt one); everything else about the loop — counting frames, the weight push, the evaluation schedule, the
training-return log (the env's return, logged and never trained on), the checkpoint after every batch — is
written once here, as :class:`OnPolicyTrainer` on the :class:`~torchrl_irl.trainers.base.Trainer` protocol.
"""

from __future__ import annotations

import logging
import math
import time
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from typing import Any

import torch
from tensordict import TensorDictBase
from tqdm import tqdm

from torchrl_irl.devices import to_device
from torchrl_irl.trainers.base import Trainer, TrainerHooks, TrainerState, TrainResult

logger = logging.getLogger(__name__)

__all__ = ["OnPolicyState", "OnPolicyTrainer"]


@dataclass
class OnPolicyState(TrainerState):
    """Counters of an on-policy run (checkpointed): ``step`` counts env frames (also ``frames``), ``batches`` the
    policy steps."""

    batches: int = 0

    @property
    def frames(self) -> int:
        return self.step

    @frames.setter
    def frames(self, value: int) -> None:
        self.step = value

    def load_state_dict(self, state: dict[str, Any]) -> None:
        super().load_state_dict(state)
        self.batches = int(self.batches)


class OnPolicyTrainer(Trainer):
    """Collect → relabel → GAE → policy update until the collector is exhausted; a step is one batch.

    The hooks (:class:`~torchrl_irl.trainers.base.TrainerHooks`) run after each batch: evaluation every
    ``hooks.eval_interval`` frames (and after the last batch), logging, the checkpoint.

    Args:
        collector: yields TED batches; must have ``update_policy_weights_()`` and ``shutdown()``.

    Keyword Args:
        relabel: writes the training reward into ``("next", "reward")`` (``None``: the env's own).
        value_estimator: the advantage module (TorchRL GAE), run under ``no_grad``.
        policy_update: the policy (and value) update, returning its scalars.
        device: the learner's; each batch moves there once (a no-op for collectors that deliver there).
        total_frames, desc: the progress bar's total and label.
        hooks, state: see :class:`~torchrl_irl.trainers.base.Trainer`.
    """

    unit = "frames"

    def __init__(
        self,
        collector: Iterable[TensorDictBase] | None,
        *,
        relabel: Callable[[TensorDictBase], TensorDictBase] | None,
        value_estimator: Callable[[TensorDictBase], Any],
        policy_update: Callable[[TensorDictBase], dict[str, float]],
        device: torch.device | str | None = None,
        total_frames: int | None = None,
        desc: str = "on-policy",
        hooks: TrainerHooks | None = None,
        state: OnPolicyState | None = None,
    ) -> None:
        super().__init__(hooks=hooks, state=state if state is not None else OnPolicyState())
        self.collector, self.relabel, self.value_estimator = collector, relabel, value_estimator
        self.policy_update, self.device, self.total_frames, self.desc = policy_update, device, total_frames, desc

    def evaluate(self, metrics: dict[str, float] | None = None) -> dict[str, float]:
        res = super().evaluate(metrics)
        if res:
            logger.info(
                "frames=%d eval_return=%.1f train_return=%s kl=%.4f elapsed=%.0fs",
                self.state.frames,
                res.get("eval/return", math.nan),
                f"{(metrics or {}).get('train/episode_return', math.nan):.1f}",
                float((metrics or {}).get("policy/kl", math.nan)),
                time.perf_counter() - self._clock,
            )
        return res

    def train(self, *, final_eval: bool = False) -> TrainResult:
        """Run the collector to its end (``state`` updated in place) and shut it down; ``final_eval``: evaluate
        after the last batch too when no scheduled evaluation fell on it (the recipes run their own final one)."""
        st = self.state
        pbar = tqdm(total=self.total_frames, initial=st.frames, desc=self.desc, disable=not self.hooks.progress)
        t_batch = time.perf_counter()
        for batch in self.collector:
            previous = st.frames
            metrics = self._step(batch, t_batch)
            if "train/episode_return" in metrics:
                postfix = {"ret": f"{metrics['train/episode_return']:.0f}"}
                if "policy/kl" in metrics:
                    postfix["kl"] = f"{metrics['policy/kl']:.4f}"
                pbar.set_postfix(**postfix)
            pbar.update(st.frames - previous)
            stop = self.end_step(previous, metrics)
            t_batch = time.perf_counter()
            if stop:
                break
        self.collector.shutdown()
        pbar.close()
        if not final_eval:
            self._evaluated_at = st.step
        return self.finish(policy_steps=st.batches)

    def _step(self, batch: TensorDictBase, t_batch: float) -> dict[str, float]:
        st = self.state
        t_collected = time.perf_counter()
        batch = to_device(batch, self.device)
        n = batch.numel()
        st.frames += n
        st.batches += 1
        if self.relabel is not None:
            batch = self.relabel(batch)
        with torch.no_grad():
            self.value_estimator(batch)
        info = self.policy_update(batch)
        self.collector.update_policy_weights_()  # TorchRL's weight push to the workers (cheap in-process)
        t_updated = time.perf_counter()
        metrics = {
            **info,
            "train/reward_mean": batch["next", "reward"].mean().item(),
            "perf/env_steps_per_s": n / (t_updated - t_batch),
            "perf/update_fraction": (t_updated - t_collected) / (t_updated - t_batch),
        }
        done = batch["next", "done"].squeeze(-1)
        if done.any():  # the env's (true) return of the episodes that ended: logged, never trained on
            metrics["train/episode_return"] = batch["next", "episode_reward"].squeeze(-1)[done].mean().item()
        return metrics
