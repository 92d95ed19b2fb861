"""Behavioural-cloning training loop: minibatch SGD on demos with best-on-validation selection."""

from __future__ import annotations

import copy
import logging
from dataclasses import dataclass

import torch
from tensordict import TensorDictBase
from tqdm import tqdm

from torchrl_irl.data.demos import EPISODE_KEY
from torchrl_irl.data.validate import check_batch_size
from torchrl_irl.objectives.bc import BehaviorCloningLoss
from torchrl_irl.trainers.base import Trainer, TrainerHooks, TrainerState, TrainResult

logger = logging.getLogger(__name__)

__all__ = ["BCState", "BCTrainer", "split_episodes", "validation_metrics"]


def split_episodes(
    demos: TensorDictBase, val_fraction: float, *, generator: torch.Generator | None = None
) -> tuple[TensorDictBase, TensorDictBase | None]:
    """Split demos by whole episodes (never inside one) into train and validation sets.

    With a single episode, or ``val_fraction=0``, there is no validation set (``None``).
    """
    if not 0.0 <= val_fraction < 1.0:
        raise ValueError(f"val_fraction: expected 0 <= val_fraction < 1, got {val_fraction}.")
    ids = torch.unique(demos[EPISODE_KEY])
    n_val = int(round(val_fraction * ids.numel()))
    if n_val == 0 or ids.numel() < 2:
        return demos, None
    n_val = min(n_val, ids.numel() - 1)
    perm = ids[torch.randperm(ids.numel(), generator=generator)]
    val_mask = torch.isin(demos[EPISODE_KEY], perm[:n_val])
    return demos[~val_mask], demos[val_mask]


@dataclass
class BCState(TrainerState):
    """Progress of a BC run (checkpointed): gradient steps, the best validation value so far, the eval curve.

    ``best_val_loss`` holds the selection metric's best value (``loss_bc`` or ``action_mse``, lower is better).
    """

    best_val_loss: float = float("inf")
    best_step: int = 0

    def load_state_dict(self, state: dict) -> None:
        super().load_state_dict(state)
        self.best_val_loss = float(self.best_val_loss)
        self.best_step = int(self.best_step)


SELECT_METRICS = ("auto", "loss_bc", "action_mse")


@torch.no_grad()
def validation_metrics(loss: BehaviorCloningLoss, demos: TensorDictBase, chunk: int = 8192) -> dict[str, float]:
    """Means over a whole set of ``loss_bc`` and, for continuous actions, ``action_mse`` (deterministic action)."""
    totals: dict[str, float] = {}
    n = 0
    for part in demos.split(chunk):
        out = loss(part)
        rows = part.shape[0]
        lb = out["loss_bc"]
        total = float(lb) * rows if loss.reduction == "mean" else float(lb.sum())
        totals["loss_bc"] = totals.get("loss_bc", 0.0) + total
        if "action_mse" in out.keys():
            totals["action_mse"] = totals.get("action_mse", 0.0) + float(out["action_mse"]) * rows
        n += rows
    return {k: v / max(n, 1) for k, v in totals.items()}


def _resolve_select_metric(select_metric: str, metrics: dict[str, float]) -> str:
    if select_metric not in SELECT_METRICS:
        raise ValueError(f"select_metric: expected one of {SELECT_METRICS}, got {select_metric!r}.")
    if select_metric == "auto":
        return "action_mse" if "action_mse" in metrics else "loss_bc"
    if select_metric not in metrics:
        raise ValueError(
            f"select_metric: {select_metric!r} is not computed for this policy (have {sorted(metrics)}); "
            "action_mse exists only for continuous actions. Use select_metric='loss_bc' or 'auto'."
        )
    return select_metric


class BCTrainer(Trainer):
    """Behavioural cloning: minibatch SGD on demonstrations with best-on-validation selection.

    Why 12 parameters: a trainer is built from its parts, each passed by keyword so the recipe shows what the loop uses.

    Every ``val_interval`` steps the validation metrics are computed; the actor with the lowest ``select_metric``
    is copied into ``best_actor`` (with no validation set, the last actor is kept). ``select_metric="auto"``
    selects on the deterministic action's squared error for continuous actions and on ``loss_bc``
    (cross-entropy) for discrete ones: a held-out NLL also rewards a well-calibrated variance, which the
    deterministic evaluation never uses. The hooks (:class:`~torchrl_irl.trainers.base.TrainerHooks`) run at
    each validation: evaluation every ``hooks.eval_interval`` gradient steps, logging, checkpoint.

    Args:
        loss: the BC loss over the policy being trained.
        train: training transitions (validated, normalised).
        val: held-out transitions (whole episodes), or ``None``.
        optimizer: over ``loss.parameters()``.

    Keyword Args:
        num_steps: gradient steps of the whole run.
        batch_size: rows per gradient step, drawn uniformly with ``generator``.
        best_actor: receives the selected actor's weights.
        val_interval: gradient steps between validations.
        select_metric: ``auto`` | ``loss_bc`` | ``action_mse``.
        generator: the minibatch sampler's RNG (checkpointed by the caller).
        hooks, state: see :class:`~torchrl_irl.trainers.base.Trainer`.
    """

    unit = "gradient steps"

    def __init__(
        self,
        loss: BehaviorCloningLoss,
        train: TensorDictBase,
        val: TensorDictBase | None,
        optimizer: torch.optim.Optimizer,
        *,
        num_steps: int,
        batch_size: int,
        best_actor: torch.nn.Module,
        val_interval: int = 500,
        select_metric: str = "auto",
        generator: torch.Generator | None = None,
        hooks: TrainerHooks | None = None,
        state: BCState | None = None,
    ) -> None:
        super().__init__(hooks=hooks, state=state if state is not None else BCState())
        check_batch_size(train, batch_size, key="batch_size")
        if val is not None and val.shape[0] == 0:
            raise ValueError(
                "val: the validation set is empty (0 rows, expected >= 1). Pass val=None to keep the last actor, "
                "or hold out whole episodes with split_episodes()."
            )
        if select_metric not in SELECT_METRICS:
            raise ValueError(f"select_metric: expected one of {SELECT_METRICS}, got {select_metric!r}.")
        self.loss, self.train_data, self.val_data, self.optimizer = loss, train, val, optimizer
        self.num_steps, self.batch_size, self.best_actor = num_steps, batch_size, best_actor
        self.val_interval, self.select_metric, self.generator = val_interval, select_metric, generator

    def train(self, *, final_eval: bool = False) -> TrainResult:
        """Train from ``state.step`` to ``num_steps``; ``final_eval``: evaluate the last actor at the end too."""
        st, loss = self.state, self.loss
        n = self.train_data.shape[0]
        pbar = tqdm(total=self.num_steps, initial=st.step, desc="bc", disable=not self.hooks.progress)
        actor = loss.actor_network
        running: list[float] = []
        last_report = st.step
        while st.step < self.num_steps:
            idx = torch.randint(0, n, (self.batch_size,), generator=self.generator)
            out = loss(self.train_data[idx])
            total = out["loss_bc"] + out["loss_entropy"] + out["loss_l2"]
            self.optimizer.zero_grad(set_to_none=True)
            total.backward()
            self.optimizer.step()
            st.step += 1
            running.append(out["loss_bc"].item())
            pbar.update(1)
            if st.step % self.val_interval == 0 or st.step == self.num_steps:
                metrics = {"train/loss_bc": sum(running) / len(running), "train/entropy": float(out["entropy"])}
                running.clear()
                self._select(actor, metrics, pbar)
                self.end_step(last_report, metrics)
                last_report = st.step
        pbar.close()
        if not final_eval:
            self._evaluated_at = st.step  # the caller evaluates the selected actor itself
        return self.finish(best_step=st.best_step, best_val_loss=st.best_val_loss)

    def _select(self, actor: torch.nn.Module, metrics: dict[str, float], pbar: tqdm) -> None:
        st = self.state
        if self.val_data is not None:
            vm = validation_metrics(self.loss, self.val_data)
            metrics.update({f"validation/{k}": x for k, x in vm.items()})
            v = vm[_resolve_select_metric(self.select_metric, vm)]
            if v < st.best_val_loss:
                st.best_val_loss, st.best_step = v, st.step
                self.best_actor.load_state_dict(copy.deepcopy(actor.state_dict()))
            pbar.set_postfix(val=f"{v:.3f}")
        else:
            self.best_actor.load_state_dict(copy.deepcopy(actor.state_dict()))
            st.best_step = st.step
        metrics["validation/best_step"] = st.best_step
