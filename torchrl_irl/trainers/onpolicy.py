"""The plain on-policy loop the TRPO and reward-transfer recipes share: collect → (relabel) → GAE → policy update,
with evaluation on the env's true reward, TensorBoard scalars, progress bar and checkpoints.

The reward a policy is trained on is the recipe's business (``relabel``: the env's own, a learned one, a soft
MaxEnt one); everything else about the loop — counting frames, the weight push, the evaluation schedule, the
training-return log (the env's return, logged and never trained on), the checkpoint after every batch and the
forced one at the end — is written once here.
"""

from __future__ import annotations

import logging
import time
from collections.abc import Callable, Iterable
from typing import Any

import torch
from tensordict import TensorDictBase
from tqdm import tqdm

from torchrl_irl.devices import to_device

logger = logging.getLogger(__name__)

__all__ = ["run_onpolicy_loop"]


def run_onpolicy_loop(
    *,
    collector: Iterable[TensorDictBase],
    relabel: Callable[[TensorDictBase], TensorDictBase] | None,
    gae: Callable[[TensorDictBase], Any],
    update: Callable[[TensorDictBase], dict[str, float]],
    actor: Any,
    evaluator: Any,
    run: Any,
    ckpt: Any,
    progress: dict[str, Any],
    start_wall: float,
    total_frames: int,
    eval_interval: int,
    eval_episodes: int,
    seed: int,
    device: torch.device,
    desc: str,
    show_progress: bool,
) -> None:
    """Run ``collector`` to its end, updating ``progress`` (frames, batches, wall time, eval curve) in place.

    Args:
        collector: yields TED batches; must have ``update_policy_weights_()`` and ``shutdown()``.
        relabel: writes the training reward into ``("next", "reward")`` (``None``: the env's own).
        gae: the advantage module, run under ``no_grad``.
        update: the policy (and value) update, returning its scalars.
        evaluator: a :class:`~torchrl_irl.eval.BatchedEvaluator` on the env's true reward.
        run, ckpt: the recipe's :class:`~torchrl_irl.trainers.RunContext` and its checkpointer.
        progress: the checkpointed progress dict; ``start_wall``: its wall time when this session started.
    """
    pbar = tqdm(total=total_frames, initial=progress["frames"], desc=desc, disable=not show_progress)
    next_eval = (progress["frames"] // eval_interval + 1) * eval_interval
    t_batch = time.perf_counter()
    for batch in collector:
        t_collected = time.perf_counter()
        batch = to_device(batch, device)  # once per batch (the lean and torchrl collectors already deliver there)
        n = batch.numel()
        progress["frames"] += n
        progress["batches"] += 1
        if relabel is not None:
            batch = relabel(batch)
        with torch.no_grad():
            gae(batch)
        info = update(batch)
        collector.update_policy_weights_()  # TorchRL's weight push to the workers (cheap in-process)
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
            postfix = {"ret": f"{metrics['train/episode_return']:.0f}"}
            if "policy/kl" in info:
                postfix["kl"] = f"{info['policy/kl']:.4f}"
            pbar.set_postfix(**postfix)
        if progress["frames"] >= next_eval:
            next_eval = (progress["frames"] // eval_interval + 1) * eval_interval
            with torch.random.fork_rng(devices=[]):  # evaluation never perturbs training randomness
                res = evaluator(actor, num_episodes=eval_episodes, seed=seed + 10_000)
            metrics["eval/return"] = res.mean_return
            progress["eval_curve"].append([progress["frames"], res.mean_return])
            logger.info(
                "frames=%d eval_return=%.1f train_return=%s kl=%.4f elapsed=%.0fs",
                progress["frames"],
                res.mean_return,
                f"{metrics.get('train/episode_return', float('nan')):.1f}",
                float(info.get("policy/kl", float("nan"))),
                start_wall + run.elapsed(),
            )
        pbar.update(n)
        run.log(metrics, step=progress["frames"])
        progress["wall_time_s"] = start_wall + run.elapsed()
        ckpt.save(progress["frames"])
        t_batch = time.perf_counter()
    collector.shutdown()
    pbar.close()
    progress["wall_time_s"] = start_wall + run.elapsed()
    ckpt.save(progress["frames"], force=True)
