"""TRPO on the env's true reward -- or on a learned one -- as a plain TorchRL loop: Collector -> GAE -> TRPO step
-> value fit.

    python recipes/trpo/train.py env=HalfCheetah-v5 total_frames=1000000
    python recipes/trpo/train.py env=Pendulum-v1 reward_from=runs/airl_Pendulum-v1_seed0 reward_form=airl \
        total_frames=122880 gamma=0.95 num_envs=8           # a fresh policy on an exported reward

With ``reward_from=<run dir>`` the policy is trained on the reward that run exported
(:meth:`~torchrl_irl.rewards.transform.LearnedReward.from_run`, the collector's ``postproc``); the env reward is
kept for evaluation only (``("next","env_reward")``, the evaluation and ``train/episode_return``).

Writes TensorBoard events (return, KL, entropy, value loss, line-search statistics), rotated checkpoints and
``summary.json`` (final deterministic evaluation return, env steps, wall time, env steps/s) under
``<log_dir>/trpo_<env>_seed<seed>/``. Resumable: rerun with ``resume=true`` and it continues from the newest
checkpoint (policy and value weights, the critic's Adam state, RNG, frame counter, evaluation curve). The
episode that was running when the run stopped is not resumed: collection restarts from a fresh reset.
"""

from __future__ import annotations

import logging
import sys
import time
from pathlib import Path

import torch
from tensordict.nn import InteractionType
from torchrl.collectors import Collector
from torchrl.envs import SerialEnv
from torchrl.objectives.value import GAE
from tqdm import tqdm

from torchrl_irl.envs import make_env
from torchrl_irl.eval import BatchedEvaluator
from torchrl_irl.networks import make_actor, make_value
from torchrl_irl.objectives.trpo import TRPOLoss
from torchrl_irl.rewards.transform import LearnedReward
from torchrl_irl.trainers import RunContext, load_config, seed_everything, write_summary
from torchrl_irl.trainers.adversarial_recipe import set_log_std

logger = logging.getLogger("recipes.trpo")


def main(argv: list[str]) -> dict:
    # -- config -------------------------------------------------------------------------------------------------
    cfg = load_config(Path(__file__).with_name("config.yaml"), argv)
    if cfg.device != "cpu":
        raise ValueError(f"device: this recipe runs on 'cpu' only for now, got {cfg.device!r}.")
    if cfg.frames_per_batch % cfg.num_envs:
        raise ValueError(f"frames_per_batch ({cfg.frames_per_batch}) must be a multiple of num_envs ({cfg.num_envs}).")
    torch.set_num_threads(cfg.num_threads)
    seed_everything(cfg.seed)

    # -- envs ---------------------------------------------------------------------------------------------------
    if cfg.num_envs == 1:
        env = make_env(cfg.env, seed=cfg.seed)
    else:
        env = SerialEnv(cfg.num_envs, lambda: make_env(cfg.env))
        env.set_seed(cfg.seed)
    evaluator = BatchedEvaluator(cfg.env)  # all episodes in lock-step
    obs_dim = env.observation_spec["observation"].shape[-1]

    # -- networks and loss --------------------------------------------------------------------------------------
    actor = make_actor(
        env.action_spec_unbatched,
        obs_dim,
        hidden_sizes=tuple(cfg.hidden_sizes),
        activation=cfg.activation,
        state_dependent_scale=False,
    )
    set_log_std(actor, cfg.init_log_std)
    critic = make_value(obs_dim, hidden_sizes=tuple(cfg.hidden_sizes))
    loss = TRPOLoss(
        actor,
        critic,
        max_kl=cfg.max_kl,
        damping=cfg.damping,
        cg_iters=cfg.cg_iters,
        cg_residual_tol=cfg.cg_residual_tol,
        backtrack_iters=cfg.backtrack_iters,
        backtrack_coeff=cfg.backtrack_coeff,
        entropy_coeff=cfg.entropy_coeff,
        normalize_advantage=cfg.normalize_advantage,
        loss_critic_type=cfg.loss_critic_type,
    )
    gae = GAE(gamma=cfg.gamma, lmbda=cfg.gae_lambda, value_network=critic, average_gae=False)
    # a learned reward exported by an IRL run relabels every batch before GAE (forms: LearnedReward.from_run)
    learned = None
    if cfg.reward_from:
        learned = LearnedReward.from_run(cfg.reward_from, form=cfg.reward_form)
        logger.info(
            "training on the learned reward of %s: %s (form %r)", cfg.reward_from, learned.description, learned.form
        )
    critic_optim = torch.optim.Adam(critic.parameters(), lr=cfg.critic_lr)

    # -- run directory, checkpoints (restored in place on resume=true) ------------------------------------------
    run = RunContext(cfg, "trpo")
    progress = {"frames": 0, "batches": 0, "rejected_steps": 0, "wall_time_s": 0.0, "eval_curve": []}
    ckpt = run.checkpointer(cfg.checkpoint_interval, loss=loss, critic_optim=critic_optim, progress=progress)
    start_frames, start_wall = progress["frames"], progress["wall_time_s"]
    env.set_seed(cfg.seed + progress["frames"])  # a resumed run does not replay the first episodes

    # -- loop: collect -> GAE -> TRPO step -> value fit ---------------------------------------------------------
    remaining = cfg.total_frames - progress["frames"]
    pbar = tqdm(total=cfg.total_frames, initial=progress["frames"], desc=f"trpo {cfg.env}")
    next_eval = (progress["frames"] // cfg.eval_interval + 1) * cfg.eval_interval
    if remaining > 0:
        collector = Collector(
            env,
            actor,
            frames_per_batch=cfg.frames_per_batch,
            total_frames=remaining,
            exploration_type=InteractionType.RANDOM,
            postproc=learned,
        )
        t_batch = time.perf_counter()
        for batch in collector:
            t_collected = time.perf_counter()
            n = batch.numel()
            progress["frames"] += n
            progress["batches"] += 1
            with torch.no_grad():
                gae(batch)
            info = loss.policy_step(batch)
            progress["rejected_steps"] += int(not info["step_accepted"])
            flat = batch.reshape(-1)
            critic_losses = []
            for _ in range(cfg.critic_epochs):
                for idx in torch.randperm(n).split(cfg.critic_minibatch_size):
                    value_loss = loss.loss_critic(flat[idx])
                    critic_optim.zero_grad(set_to_none=True)
                    value_loss.backward()
                    critic_optim.step()
                    critic_losses.append(value_loss.detach())
            t_updated = time.perf_counter()

            metrics = {
                "trpo/kl": info["kl"].item(),
                "trpo/entropy": info["entropy"].item(),
                "trpo/step_fraction": info["step_fraction"].item(),
                "trpo/line_search_iterations": info["line_search_iterations"].item(),
                "trpo/cg_residual": info["cg_residual"].item(),
                "trpo/expected_improvement": info["expected_improvement"].item(),
                "trpo/actual_improvement": info["actual_improvement"].item(),
                "trpo/rejected_steps": progress["rejected_steps"],
                "critic/loss": torch.stack(critic_losses).mean().item(),
                "train/reward_mean": batch["next", "reward"].mean().item(),
                "perf/env_steps_per_s": n / (t_updated - t_batch),
                "perf/update_fraction": (t_updated - t_collected) / (t_updated - t_batch),
            }
            done = batch["next", "done"].squeeze(-1)
            if done.any():
                metrics["train/episode_return"] = batch["next", "episode_reward"][done].mean().item()
                pbar.set_postfix(ret=f"{metrics['train/episode_return']:.0f}", kl=f"{metrics['trpo/kl']:.4f}")
            if progress["frames"] >= next_eval:
                next_eval += cfg.eval_interval
                res = evaluator(actor, num_episodes=cfg.eval_episodes, seed=cfg.seed + 10_000)
                metrics["eval/return"] = res.mean_return
                progress["eval_curve"].append([progress["frames"], res.mean_return])
                logger.info(
                    "frames=%d eval_return=%.1f train_return=%s kl=%.4f elapsed=%.0fs",
                    progress["frames"],
                    res.mean_return,
                    f"{metrics.get('train/episode_return', float('nan')):.1f}",
                    metrics["trpo/kl"],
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
        "env_steps": progress["frames"],
        "env_steps_this_session": progress["frames"] - start_frames,
        "policy_steps": progress["batches"],
        "rejected_policy_steps": progress["rejected_steps"],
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
    logging.basicConfig(level=logging.INFO, format="%(asctime)s %(name)s %(levelname)s %(message)s")
    main(sys.argv[1:])
