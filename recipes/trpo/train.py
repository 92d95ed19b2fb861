"""TRPO on the env's true reward -- or on a learned one -- as a plain TorchRL loop: collector -> GAE -> TRPO step
-> value fit.

    python recipes/trpo/train.py env=HalfCheetah-v5 total_frames=1000000
    python recipes/trpo/train.py env=Pendulum-v1 reward_from=runs/airl_Pendulum-v1_seed0 reward_form=airl \
        gamma=0.95 gae_lambda=0.95 num_envs=8 frames_per_batch=2048 init_log_std=0 total_frames=122880

With ``reward_from=<run dir>`` the policy is trained on the reward that IRL run exported
(:meth:`~torchrl_irl.rewards.transform.LearnedReward.from_run`, every batch relabelled before GAE); the env reward
is kept for evaluation only (``("next","env_reward")``, the evaluation and ``train/episode_return``).

The policy step is the same :class:`~torchrl_irl.trainers.updates.TRPOUpdate` the GAIL/AIRL/GCL recipes use
(:func:`~torchrl_irl.trainers.builders.make_policy_update`), on the same collectors
(:func:`~torchrl_irl.trainers.builders.make_collector`: ``collector=lean`` for gymnasium ids, with an exact
resume; ``collector=torchrl`` for any env), in :class:`~torchrl_irl.trainers.onpolicy.OnPolicyTrainer`. Writes
TensorBoard events (return, KL, entropy, value loss, line-search statistics), rotated checkpoints and
``summary.json`` (final deterministic evaluation return, env steps, wall time, env steps/s) under
``<log_dir>/trpo_<env>_seed<seed>/``. Resumable: rerun with ``resume=true`` and it continues from the newest
checkpoint (policy and value weights, the critic's Adam state, RNG, frame counter, evaluation curve, and with
``collector=lean`` the episodes in progress).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Literal

from torchrl_irl.config import CollectorConfig, EvalConfig, PolicyConfig, RunConfig, TRPOConfig, group, option
from torchrl_irl.config.transfer import DynamicsEnvConfig, RewardSourceConfig


@dataclass
class TRPOPolicyConfig(PolicyConfig):
    """The tanh-Gaussian policy (state-independent log-std), its value function, and GAE."""

    optimizer: Literal["trpo"] = option("trpo", "this recipe's policy step: TRPOLoss", alias="policy_optimizer")


@dataclass
class TRPOStepConfig(TRPOConfig):
    """torchrl_irl's TRPOLoss (the constructor's names and defaults, except max_kl) and the value fit."""

    cg_residual_tol: float = option(1.0e-10, "conjugate-gradient stop on the residual")


@dataclass
class Config:
    env: DynamicsEnvConfig = group(DynamicsEnvConfig, id="HalfCheetah-v5")
    collector: CollectorConfig = group(CollectorConfig, num_envs=4, total_frames=1_000_000)
    policy: TRPOPolicyConfig = group(TRPOPolicyConfig, init_log_std=-0.5, gamma=0.99, gae_lambda=0.97)
    trpo: TRPOStepConfig = field(default_factory=TRPOStepConfig)
    reward: RewardSourceConfig = field(default_factory=RewardSourceConfig)  # null: the env's own reward
    eval: EvalConfig = group(EvalConfig, interval=50_000, episodes=3)
    run: RunConfig = group(RunConfig, checkpoint_interval=50_000)


if __name__ == "__main__":  # --help and bad overrides are answered before the heavy imports below
    from torchrl_irl.cli import preflight

    preflight(Config, prog="python recipes/trpo/train.py")

import logging

import torch

from torchrl_irl.config import load
from torchrl_irl.devices import resolve_device, to_device
from torchrl_irl.envs import dynamics_env_id, make_env
from torchrl_irl.eval import BatchedEvaluator
from torchrl_irl.rewards.transform import LearnedReward
from torchrl_irl.trainers import GeneratorState, RunContext, run_cli, seed_everything, write_summary
from torchrl_irl.trainers.base import TrainerHooks
from torchrl_irl.trainers.builders import (
    make_actor_critic,
    make_collector,
    make_gae,
    make_policy_update,
    resolve_collector,
    set_log_std,
)
from torchrl_irl.trainers.onpolicy import OnPolicyTrainer

logger = logging.getLogger("recipes.trpo")


def main(argv: list[str]) -> dict:
    # -- config -------------------------------------------------------------------------------------------------
    cfg = load(Config, argv)
    device = resolve_device(cfg.run.device)  # the learner's; the envs step on the CPU
    c, seed = cfg.collector, cfg.env.seed
    if c.frames_per_batch % c.num_envs:
        raise ValueError(f"frames_per_batch ({c.frames_per_batch}) must be a multiple of num_envs ({c.num_envs}).")
    torch.set_num_threads(cfg.run.num_threads)
    seed_everything(seed)
    env_id = dynamics_env_id(cfg.env.id, cfg.env.dynamics)  # cfg.env.id itself unless dynamics= edits the physics
    kind = resolve_collector(c.kind, env_id)
    if env_id != cfg.env.id and kind not in ("lean", "torchrl"):
        raise ValueError(
            f"collector={c.kind}: a changed-dynamics env is registered in this process only; use collector=lean "
            "or collector=torchrl with dynamics=..."
        )

    # -- networks, the policy update (TRPOLoss + value fit, as in the adversarial recipes), the reward ------------
    probe_env = make_env(env_id)
    obs_dim = probe_env.observation_spec["observation"].shape[-1]
    actor, critic = make_actor_critic(cfg.policy, probe_env.action_spec_unbatched, obs_dim, in_key="observation")
    probe_env.close()
    set_log_std(actor, cfg.policy.init_log_std)
    actor, critic = to_device(actor, device), to_device(critic, device)
    policy_generator = torch.Generator().manual_seed(seed + 2)
    update, update_parts = make_policy_update(
        cfg.policy, None, cfg.trpo, actor, critic, generator=policy_generator, cg_residual_tol=cfg.trpo.cg_residual_tol
    )
    # a learned reward exported by an IRL run relabels every batch before GAE (forms: LearnedReward.from_run);
    # ("next","reward") learned, the env's moves to ("next","env_reward")
    src = cfg.reward
    learned = (
        to_device(LearnedReward.from_run(src.reward_from, form=src.reward_form), device) if src.reward_from else None
    )
    if learned is not None:
        logger.info("training on the reward of %s: %s (form %r)", src.reward_from, learned.description, learned.form)

    # -- the trainer, its collector and checkpoints (restored in place on resume=true) ---------------------------
    evaluator = BatchedEvaluator(env_id)  # all episodes in lock-step

    def evaluate() -> dict[str, float]:
        return {"eval/return": evaluator(actor, num_episodes=cfg.eval.episodes, seed=seed + 10_000).mean_return}

    run = RunContext(cfg, "trpo")
    trainer = OnPolicyTrainer(
        None,
        relabel=learned,
        value_estimator=make_gae(cfg.policy, critic),
        policy_update=update,
        device=device,
        total_frames=c.total_frames,
        desc=f"trpo {cfg.env.id}",
        hooks=TrainerHooks(evaluate=evaluate, eval_interval=cfg.eval.interval, log=run.log, progress=cfg.run.progress),
    )
    parts = {"actor": actor, "critic": critic, **update_parts, "policy_generator": GeneratorState(policy_generator)}
    lean = kind == "lean"
    if lean:  # restored with the checkpoint: its episodes in progress continue bitwise
        trainer.collector = parts["collector"] = make_collector(
            c, env_id, actor, obs_norm=None, seed=seed, device=device
        )
    ckpt = run.checkpointer(cfg.run.checkpoint_interval, **parts, state=trainer)
    trainer.hooks.checkpoint = ckpt.save
    start_frames, start_wall = trainer.state.frames, trainer.state.wall_time_s
    if not lean:  # a resumed run restarts its episodes, with new reset seeds (never replays the first ones)
        trainer.collector = make_collector(
            c, env_id, actor, obs_norm=None, seed=seed, device=device, frames_done=start_frames
        )

    # -- loop: collect -> (learned reward) -> GAE -> TRPO step -> value fit -----------------------------------------
    result = trainer.train()
    ckpt.save(result.steps, force=True)

    # -- final evaluation and summary ---------------------------------------------------------------------------
    res = evaluator(actor, num_episodes=cfg.eval.final_episodes, seed=seed + 20_000)
    evaluator.close()
    st, wall = trainer.state, start_wall + run.elapsed()
    summary = {
        "env": cfg.env.id,
        "env_id": env_id,
        "dynamics": cfg.env.dynamics,
        "algo": "trpo",
        "seed": seed,
        "collector": resolve_collector(c.kind, cfg.env.id),
        "env_steps": st.frames,
        "env_steps_this_session": st.frames - start_frames,
        "policy_steps": st.batches,
        "rejected_policy_steps": update.rejected_steps,
        "final_eval_return": res.mean_return,
        "final_eval_return_std": res.std_return,
        "final_eval_episodes": cfg.eval.final_episodes,
        "eval_curve": [[step, ret] for step, ret, _ in result.eval_curve],
        "wall_time_s": wall,
        "env_steps_per_s": st.frames / max(wall, 1e-9),
        "command": "python recipes/trpo/train.py " + " ".join(argv),
        "reward_from": src.reward_from,
        "reward_form": learned.form if learned is not None else "env",
        "reward_description": learned.description if learned is not None else "the env's own reward",
    }
    write_summary(run.run_dir, summary)
    run.close()
    logger.info("summary: %s", summary)
    return summary


if __name__ == "__main__":
    run_cli(main)
