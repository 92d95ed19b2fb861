"""TRPO on the env's true reward -- or on a learned one -- as a plain TorchRL loop: collector -> GAE -> TRPO step
-> value fit.

    python recipes/trpo/train.py env=HalfCheetah-v5 total_frames=1000000
    python recipes/trpo/train.py env=Pendulum-v1 reward_from=runs/airl_Pendulum-v1_seed0 reward_form=airl \
        gamma=0.95 gae_lambda=0.95 num_envs=8 frames_per_batch=2048 init_log_std=0 total_frames=122880

With ``reward_from=<run dir>`` the policy is trained on the reward that IRL run exported
(:meth:`~torchrl_irl.rewards.transform.LearnedReward.from_run`, every batch relabelled before GAE); the env reward
is kept for evaluation only (``("next","env_reward")``, the evaluation and ``train/episode_return``).

The policy step is the same :class:`~torchrl_irl.trainers.updates.TRPOUpdate` the GAIL/AIRL/GCL recipes use
(:func:`~torchrl_irl.trainers.adversarial_recipe.build_policy_update`), on the same collectors
(:func:`~torchrl_irl.trainers.adversarial_recipe.build_collector`: ``collector=lean`` for gymnasium ids, with an
exact resume; ``collector=torchrl`` for any env). Writes TensorBoard events (return, KL, entropy, value loss,
line-search statistics), rotated checkpoints and ``summary.json`` (final deterministic evaluation return, env
steps, wall time, env steps/s) under ``<log_dir>/trpo_<env>_seed<seed>/``. Resumable: rerun with ``resume=true``
and it continues from the newest checkpoint (policy and value weights, the critic's Adam state, RNG, frame
counter, evaluation curve, and with ``collector=lean`` the episodes in progress).
"""

from __future__ import annotations

if __name__ == "__main__":  # --help and bad overrides are answered before the heavy imports below
    from torchrl_irl.cli import preflight

    preflight(__file__)

import logging
import time
from pathlib import Path

import torch
from torchrl.objectives.value import GAE
from tqdm import tqdm

from torchrl_irl.devices import resolve_device, to_device
from torchrl_irl.envs import make_env
from torchrl_irl.eval import BatchedEvaluator
from torchrl_irl.networks import make_actor, make_value
from torchrl_irl.rewards.transform import LearnedReward
from torchrl_irl.trainers import GeneratorState, RunContext, load_config, run_cli, seed_everything, write_summary
from torchrl_irl.trainers.adversarial_recipe import (
    build_policy_update,
    collector_from_config,
    resolve_collector,
    set_log_std,
)

logger = logging.getLogger("recipes.trpo")


def main(argv: list[str]) -> dict:
    # -- config -------------------------------------------------------------------------------------------------
    cfg = load_config(Path(__file__).with_name("config.yaml"), argv)
    device = resolve_device(cfg.device)  # the learner's; the envs step on the CPU
    if cfg.frames_per_batch % cfg.num_envs:
        raise ValueError(f"frames_per_batch ({cfg.frames_per_batch}) must be a multiple of num_envs ({cfg.num_envs}).")
    torch.set_num_threads(cfg.num_threads)
    seed_everything(cfg.seed)

    # -- networks and the policy update (TRPOLoss + value fit, as in the adversarial recipes) --------------------
    probe_env = make_env(cfg.env)
    obs_dim = probe_env.observation_spec["observation"].shape[-1]
    actor = make_actor(
        probe_env.action_spec_unbatched,
        obs_dim,
        hidden_sizes=tuple(cfg.hidden_sizes),
        activation=cfg.activation,
        state_dependent_scale=False,
    )
    probe_env.close()
    actor = to_device(actor, device)
    set_log_std(actor, cfg.init_log_std)
    critic = to_device(make_value(obs_dim, hidden_sizes=tuple(cfg.hidden_sizes)), device)
    policy_generator = torch.Generator().manual_seed(cfg.seed + 2)
    update, update_components = build_policy_update("trpo", actor, critic, cfg, generator=policy_generator)
    gae = to_device(GAE(gamma=cfg.gamma, lmbda=cfg.gae_lambda, value_network=critic, average_gae=False), device)
    evaluator = BatchedEvaluator(cfg.env)  # all episodes in lock-step
    # a learned reward exported by an IRL run relabels every batch before GAE (forms: LearnedReward.from_run)
    learned = (
        to_device(LearnedReward.from_run(cfg.reward_from, form=cfg.reward_form), device) if cfg.reward_from else None
    )
    if learned is not None:
        logger.info("training on the reward of %s: %s (form %r)", cfg.reward_from, learned.description, learned.form)

    def collector_for(kind: str, total: int, seed: int):
        return collector_from_config(cfg, actor, kind=kind, obs_norm=None, total_frames=total, seed=seed)

    # -- run directory, checkpoints (restored in place on resume=true) ------------------------------------------
    run = RunContext(cfg, "trpo")
    progress = {"frames": 0, "batches": 0, "wall_time_s": 0.0, "eval_curve": []}
    lean = resolve_collector(cfg.collector, cfg.env) == "lean"
    collector = collector_for("lean", cfg.total_frames, cfg.seed) if lean else None
    components = {
        "actor": actor,
        "critic": critic,
        **update_components,
        "policy_generator": GeneratorState(policy_generator),
        "progress": progress,
    }
    if lean:
        components["collector"] = collector
    ckpt = run.checkpointer(cfg.checkpoint_interval, **components)
    start_frames, start_wall = progress["frames"], progress["wall_time_s"]
    if not lean:  # a resumed run restarts its episodes, with new reset seeds (never replays the first ones)
        collector = collector_for(cfg.collector, max(cfg.total_frames - start_frames, 0), cfg.seed + start_frames)

    # -- loop: collect -> GAE -> TRPO step -> value fit ---------------------------------------------------------
    pbar = tqdm(total=cfg.total_frames, initial=progress["frames"], desc=f"trpo {cfg.env}", disable=not cfg.progress)
    next_eval = (progress["frames"] // cfg.eval_interval + 1) * cfg.eval_interval
    t_batch = time.perf_counter()
    for batch in collector:
        t_collected = time.perf_counter()
        batch = to_device(batch, device)  # once per batch (the lean and torchrl collectors already deliver there)
        n = batch.numel()
        progress["frames"] += n
        progress["batches"] += 1
        if learned is not None:
            batch = learned(batch)  # ("next","reward") learned; the env's moves to ("next","env_reward")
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
        if done.any():
            metrics["train/episode_return"] = batch["next", "episode_reward"].squeeze(-1)[done].mean().item()
            pbar.set_postfix(ret=f"{metrics['train/episode_return']:.0f}", kl=f"{info['policy/kl']:.4f}")
        if progress["frames"] >= next_eval:
            next_eval = (progress["frames"] // cfg.eval_interval + 1) * cfg.eval_interval
            with torch.random.fork_rng(devices=[]):  # evaluation never perturbs training randomness
                res = evaluator(actor, num_episodes=cfg.eval_episodes, seed=cfg.seed + 10_000)
            metrics["eval/return"] = res.mean_return
            progress["eval_curve"].append([progress["frames"], res.mean_return])
            logger.info(
                "frames=%d eval_return=%.1f train_return=%s kl=%.4f elapsed=%.0fs",
                progress["frames"],
                res.mean_return,
                f"{metrics.get('train/episode_return', float('nan')):.1f}",
                info["policy/kl"],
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

    # -- final evaluation and summary ---------------------------------------------------------------------------
    res = evaluator(actor, num_episodes=cfg.final_eval_episodes, seed=cfg.seed + 20_000)
    evaluator.close()
    wall = start_wall + run.elapsed()
    summary = {
        "env": cfg.env,
        "algo": "trpo",
        "seed": cfg.seed,
        "collector": resolve_collector(cfg.collector, cfg.env),
        "env_steps": progress["frames"],
        "env_steps_this_session": progress["frames"] - start_frames,
        "policy_steps": progress["batches"],
        "rejected_policy_steps": update.rejected_steps,
        "final_eval_return": res.mean_return,
        "final_eval_return_std": res.std_return,
        "final_eval_episodes": cfg.final_eval_episodes,
        "eval_curve": progress["eval_curve"],
        "wall_time_s": wall,
        "env_steps_per_s": progress["frames"] / max(wall, 1e-9),
        "command": "python recipes/trpo/train.py " + " ".join(argv),
        "reward_from": cfg.reward_from,
        "reward_form": learned.form if learned is not None else "env",
        "reward_description": learned.description if learned is not None else "the env's own reward",
    }
    write_summary(run.run_dir, summary)
    run.close()
    logger.info("summary: %s", summary)
    return summary


if __name__ == "__main__":
    run_cli(main)
