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
from pathlib import Path

import torch
from torchrl.objectives.value import GAE

from torchrl_irl.devices import resolve_device, to_device
from torchrl_irl.envs import dynamics_env_id, make_env
from torchrl_irl.eval import BatchedEvaluator
from torchrl_irl.networks import make_actor, make_value
from torchrl_irl.rewards.transform import LearnedReward
from torchrl_irl.trainers import GeneratorState, RunContext, load_config, run_cli, seed_everything, write_summary
from torchrl_irl.trainers.adversarial_recipe import (
    build_collector,
    build_policy_update,
    resolve_collector,
    set_log_std,
)
from torchrl_irl.trainers.onpolicy import run_onpolicy_loop

logger = logging.getLogger("recipes.trpo")


def main(argv: list[str]) -> dict:
    # -- config -------------------------------------------------------------------------------------------------
    cfg = load_config(Path(__file__).with_name("config.yaml"), argv)
    device = resolve_device(cfg.device)  # the learner's; the envs step on the CPU
    if cfg.frames_per_batch % cfg.num_envs:
        raise ValueError(f"frames_per_batch ({cfg.frames_per_batch}) must be a multiple of num_envs ({cfg.num_envs}).")
    torch.set_num_threads(cfg.num_threads)
    seed_everything(cfg.seed)
    env_id = dynamics_env_id(cfg.env, cfg.dynamics)  # cfg.env itself unless dynamics= edits the physics
    if env_id != cfg.env and resolve_collector(cfg.collector, env_id) not in ("lean", "torchrl"):
        raise ValueError(
            f"collector={cfg.collector}: a changed-dynamics env is registered in this process only; use collector=lean "
            "or collector=torchrl with dynamics=..."
        )

    # -- networks and the policy update (TRPOLoss + value fit, as in the adversarial recipes) --------------------
    probe_env = make_env(env_id)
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
    evaluator = BatchedEvaluator(env_id)  # all episodes in lock-step
    # a learned reward exported by an IRL run relabels every batch before GAE (forms: LearnedReward.from_run)
    learned = (
        to_device(LearnedReward.from_run(cfg.reward_from, form=cfg.reward_form), device) if cfg.reward_from else None
    )
    if learned is not None:
        logger.info("training on the reward of %s: %s (form %r)", cfg.reward_from, learned.description, learned.form)

    def collector_for(kind: str, total: int, seed: int):
        return build_collector(
            kind,
            env_id,
            actor,
            obs_norm=None,
            num_envs=cfg.num_envs,
            frames_per_batch=cfg.frames_per_batch,
            total_frames=total,
            seed=seed,
            num_workers=cfg.get("num_workers") or 1,
            ray_address=cfg.get("ray_address", None),
            device=device,
        )

    # -- run directory, checkpoints (restored in place on resume=true) ------------------------------------------
    run = RunContext(cfg, "trpo")
    progress = {"frames": 0, "batches": 0, "wall_time_s": 0.0, "eval_curve": []}
    lean = resolve_collector(cfg.collector, env_id) == "lean"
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

    # -- loop: collect -> (learned reward) -> GAE -> TRPO step -> value fit -----------------------------------------
    # a learned reward: ("next","reward") learned; the env's moves to ("next","env_reward")
    run_onpolicy_loop(
        collector=collector,
        relabel=learned,
        gae=gae,
        update=update,
        actor=actor,
        evaluator=evaluator,
        run=run,
        ckpt=ckpt,
        progress=progress,
        start_wall=start_wall,
        total_frames=cfg.total_frames,
        eval_interval=cfg.eval_interval,
        eval_episodes=cfg.eval_episodes,
        seed=cfg.seed,
        device=device,
        desc=f"trpo {cfg.env}",
        show_progress=cfg.progress,
    )

    # -- final evaluation and summary ---------------------------------------------------------------------------
    res = evaluator(actor, num_episodes=cfg.final_eval_episodes, seed=cfg.seed + 20_000)
    evaluator.close()
    wall = start_wall + run.elapsed()
    summary = {
        "env": cfg.env,
        "env_id": env_id,
        "dynamics": cfg.dynamics,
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
