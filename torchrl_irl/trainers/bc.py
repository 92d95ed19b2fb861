"""Behavioural-cloning training loop: minibatch SGD on demos with best-on-validation selection."""

from __future__ import annotations

import copy
import logging
from collections.abc import Callable
from dataclasses import dataclass, field

import torch
from tensordict import TensorDictBase
from tqdm import tqdm

from torchrl_irl.data.demos import EPISODE_KEY
from torchrl_irl.data.validate import check_batch_size
from torchrl_irl.objectives.bc import BehaviorCloningLoss

logger = logging.getLogger(__name__)

__all__ = ["BCState", "split_episodes", "train_bc", "validation_metrics"]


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
class BCState:
    """Progress of a BC run (checkpointed): step counter and the best validation value so far.

    ``best_val_loss`` holds the selection metric's best value (``loss_bc`` or ``action_mse``, lower is better).
    """

    step: int = 0
    best_val_loss: float = float("inf")
    best_step: int = 0
    history: list = field(default_factory=list)

    def state_dict(self) -> dict:
        return {"step": self.step, "best_val_loss": self.best_val_loss, "best_step": self.best_step}

    def load_state_dict(self, state: dict) -> None:
        self.step = int(state["step"])
        self.best_val_loss = float(state["best_val_loss"])
        self.best_step = int(state["best_step"])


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


def train_bc(
    loss: BehaviorCloningLoss,
    train: TensorDictBase,
    val: TensorDictBase | None,
    optimizer: torch.optim.Optimizer,
    *,
    num_steps: int,
    batch_size: int,
    state: BCState,
    best_actor: torch.nn.Module,
    val_interval: int = 500,
    select_metric: str = "auto",
    callback: Callable[[int, dict], None] | None = None,
    generator: torch.Generator | None = None,
    progress: bool = True,
) -> BCState:
    """Run BC from ``state.step`` to ``num_steps`` gradient steps.

    Every ``val_interval`` steps the validation metrics are computed; the actor with the lowest
    ``select_metric`` is copied into ``best_actor`` (with no validation set, the last actor is kept).
    ``select_metric="auto"`` selects on the deterministic action's squared error for continuous actions and on
    ``loss_bc`` (cross-entropy) for discrete ones: a held-out NLL also rewards a well-calibrated variance, which
    the deterministic evaluation never uses. ``callback(step, metrics)`` is called at
    each validation (the recipe logs and checkpoints there).
    """
    check_batch_size(train, batch_size, key="batch_size")
    if val is not None and val.shape[0] == 0:
        raise ValueError(
            "val: the validation set is empty (0 rows, expected >= 1). Pass val=None to keep the last actor, "
            "or hold out whole episodes with split_episodes()."
        )
    n = train.shape[0]
    pbar = tqdm(total=num_steps, initial=state.step, desc="bc", disable=not progress)
    actor = loss.actor_network
    running = []
    while state.step < num_steps:
        idx = torch.randint(0, n, (batch_size,), generator=generator)
        out = loss(train[idx])
        total = out["loss_bc"] + out["loss_entropy"] + out["loss_l2"]
        optimizer.zero_grad(set_to_none=True)
        total.backward()
        optimizer.step()
        state.step += 1
        running.append(out["loss_bc"].item())
        pbar.update(1)
        if state.step % val_interval == 0 or state.step == num_steps:
            metrics = {"train/loss_bc": sum(running) / len(running), "train/entropy": float(out["entropy"])}
            running.clear()
            if val is not None:
                vm = validation_metrics(loss, val)
                metrics.update({f"validation/{k}": x for k, x in vm.items()})
                v = vm[_resolve_select_metric(select_metric, vm)]
                if v < state.best_val_loss:
                    state.best_val_loss, state.best_step = v, state.step
                    best_actor.load_state_dict(copy.deepcopy(actor.state_dict()))
                pbar.set_postfix(val=f"{v:.3f}")
            else:
                best_actor.load_state_dict(copy.deepcopy(actor.state_dict()))
                state.best_step = state.step
            metrics["validation/best_step"] = state.best_step
            if callback is not None:
                callback(state.step, metrics)
    pbar.close()
    return state
