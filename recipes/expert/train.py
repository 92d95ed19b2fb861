"""Train an expert with TorchRL (SAC for continuous actions, PPO for discrete) and export it.

    python recipes/expert/train.py env=HalfCheetah-v5 total_frames=100000

Writes ``<export_dir>/<env-id>/``: the weights, deterministic demonstrations (TED memmap), ``metadata.json``;
``export_dir`` defaults to the user's experts, which every recipe reads before the shipped ones
(``$TORCHRL_IRL_ASSETS``, else the platform's user data dir), never the installed package.
Resumable: rerun with ``resume=true`` (replay buffer, optimisers, RNG included).

Reads top to bottom: config → env → actor and critics → SAC (or PPO) loss, optimiser, replay → checkpoint restore →
collector and trainer → export (or a final evaluation) → summary.json.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from torchrl_irl.config import EnvConfig, RunConfig, group
from torchrl_irl.config.expert import (
    ExpertAgentConfig,
    ExpertCollectorConfig,
    ExpertEvalConfig,
    ExpertExportConfig,
    ExpertPPOConfig,
    ExpertSACConfig,
)


@dataclass
class Config:
    env: EnvConfig = group(EnvConfig, id="Pendulum-v1")
    agent: ExpertAgentConfig = field(default_factory=ExpertAgentConfig)
    collector: ExpertCollectorConfig = field(default_factory=ExpertCollectorConfig)
    sac: ExpertSACConfig = field(default_factory=ExpertSACConfig)
    ppo: ExpertPPOConfig = field(default_factory=ExpertPPOConfig)
    eval: ExpertEvalConfig = field(default_factory=ExpertEvalConfig)
    export: ExpertExportConfig = field(default_factory=ExpertExportConfig)
    run: RunConfig = group(RunConfig, checkpoint_interval=10000)


if __name__ == "__main__":  # --help and bad overrides are answered before the heavy imports below
    from torchrl_irl.cli import preflight

    preflight(Config, prog="python recipes/expert/train.py")

import copy
import logging
from functools import partial
from pathlib import Path

import torch
from torchrl.data import LazyTensorStorage, ReplayBuffer
from torchrl.envs import ExplorationType, set_exploration_type
from torchrl.objectives import ClipPPOLoss, SACLoss, SoftUpdate
from torchrl.objectives.value import GAE

from torchrl_irl.config import load
from torchrl_irl.data.experts import assets_dir, expert_dir, export_expert, resolve_export_root
from torchrl_irl.devices import resolve_device, to_device
from torchrl_irl.envs import make_env
from torchrl_irl.eval import evaluate
from torchrl_irl.networks import is_discrete, make_actor, make_qvalue, make_value
from torchrl_irl.trainers import RunContext, run_cli, seed_everything, write_summary
from torchrl_irl.trainers.base import TrainerHooks
from torchrl_irl.trainers.expert import PPOTrainer, SACStep, SACTrainer, expert_eval_curve, make_rollout_collector
from torchrl_irl.trainers.rundir import reproducing_command

logger = logging.getLogger("recipes.expert")


def main(argv: list[str] | None = None) -> dict:
    # -- config, env, networks ----------------------------------------------------------------------------------
    argv = list(argv or [])
    cfg = load(Config, argv)
    if cfg.export.enabled:
        resolve_export_root(cfg.export.export_dir)  # an export_dir inside the installed package is refused at once
    device = resolve_device(cfg.run.device)  # the learner's; the envs step on the CPU
    torch.set_num_threads(cfg.run.num_threads)
    seed_everything(cfg.env.seed)
    env = make_env(cfg.env.id, seed=cfg.env.seed)
    eval_env = make_env(cfg.env.id, seed=cfg.env.seed + 10_000)
    obs_dim = env.observation_spec["observation"].shape[-1]
    algo = cfg.agent.algo if cfg.agent.algo != "auto" else ("ppo" if is_discrete(env.action_spec) else "sac")
    run = RunContext(cfg, f"expert-{algo}")
    hidden = tuple(cfg.agent.hidden_sizes)
    actor = make_actor(env.action_spec, obs_dim, hidden_sizes=hidden)
    make_critic = partial(make_qvalue, env.action_spec) if algo == "sac" else make_value  # Q(s, a) or V(s)
    critic = make_critic(obs_dim, hidden_sizes=hidden)
    with torch.no_grad():  # lazy layers take their shapes from one reset
        td = env.reset()
        actor(td)
        critic(td)
    actor, critic = to_device(actor, device), to_device(critic, device)

    # -- loss, optimiser, replay (SAC) or advantage (PPO), collector, trainer --------------------------------------
    def evaluate_now() -> dict[str, float]:  # 3 deterministic episodes on the env's reward
        return {"eval/return": evaluate(actor, eval_env, num_episodes=3).mean_return}

    hooks = TrainerHooks(evaluate=evaluate_now, eval_interval=cfg.eval.interval, log=run.log, progress=cfg.run.progress)
    total = cfg.collector.total_frames
    collector = partial(make_rollout_collector, env, actor, device=device)  # built at train() for the frames to go
    if algo == "sac":
        s = cfg.sac
        loss = SACLoss(actor, critic, num_qvalue_nets=2, loss_function="l2", action_spec=env.action_spec)
        loss.make_value_estimator(gamma=cfg.agent.gamma)
        loss = to_device(loss, device)
        optim = torch.optim.Adam(loss.parameters(), lr=s.lr)
        buffer = ReplayBuffer(storage=LazyTensorStorage(s.buffer_size, device=device), batch_size=s.batch_size)
        # the replay keeps only what SACLoss reads: the policy writes the action alone (same draws, a sixth the cost)
        collect = partial(collector, frames_per_batch=cfg.collector.frames_per_batch, actions_only=True)
        sac_step = SACStep(loss, optim, SoftUpdate(loss, tau=s.tau), fast_path=s.sac_fast_path)
        trainer = SACTrainer(
            collect, buffer, sac_step, total_frames=total,
            init_random_frames=s.init_random_frames, utd_ratio=s.utd_ratio, hooks=hooks,
        )  # fmt: skip
        parts = {"replay_buffer": buffer}
    else:
        p = cfg.ppo
        ppo = ClipPPOLoss(
            actor, critic, clip_epsilon=p.clip_epsilon, entropy_coeff=p.entropy_coeff, normalize_advantage=True
        )
        loss = to_device(ppo, device)
        gae = to_device(GAE(gamma=cfg.agent.gamma, lmbda=p.gae_lambda, value_network=critic, average_gae=False), device)
        optim = torch.optim.Adam(loss.parameters(), lr=p.lr)
        collect = partial(collector, frames_per_batch=p.frames_per_batch)
        trainer = PPOTrainer(
            collect, loss, optim, gae, total_frames=total, epochs=p.epochs, minibatch_size=p.minibatch_size,
            hooks=hooks,
        )  # fmt: skip
        parts = {}
    # the components every expert checkpoint has had (resume=true restores them in place; `rng` is added)
    ckpt = run.checkpointer(cfg.run.checkpoint_interval, loss=loss, optim=optim, **parts, progress=trainer.progress)
    hooks.checkpoint = ckpt.save
    progress = trainer.progress  # frames, updates, wall_time_s
    trainer.train()
    ckpt.save(progress["frames"], force=True)

    # -- export (weights, demos, metadata) or a final evaluation; summary.json -----------------------------------
    summary = {"env": cfg.env.id, "algo": algo, "frames": progress["frames"], "wall_time_s": progress["wall_time_s"]}
    if cfg.export.enabled:
        # the root the recipes read unless told otherwise (demo_root=): never a path relative to the working dir
        export_root = Path(cfg.export.export_dir) if cfg.export.export_dir else assets_dir()
        meta = export_expert(
            cfg.env.id,
            actor if device.type == "cpu" else copy.deepcopy(actor).to("cpu"),  # CPU weights, CPU demo rollouts
            arch={"hidden_sizes": list(hidden), "in_key": "observation"},
            export_dir=export_root,
            seed=cfg.env.seed,
            frames=progress["frames"],
            wall_time_s=progress["wall_time_s"],
            # the command that reproduces the run: where it logged and whether it was resumed do not matter
            command=reproducing_command("python recipes/expert/train.py " + " ".join(argv)),
            algo=algo,
            eval_episodes=cfg.eval.episodes,
            num_demo_episodes=cfg.export.num_demo_episodes,
            eval_curve=expert_eval_curve(progress, run.run_dir),  # judged: flattened? beside a published reference
        )
        summary.update({k: meta[k] for k in ("expert_return_mean", "random_return_mean", "convergence", "reference")})
        summary["export_root"] = str(export_root.resolve())
        hint = "" if export_root.resolve() == assets_dir().resolve() else f" (pass demo_root={export_root.resolve()})"
        logger.info(
            "expert for %s exported to %s: the recipes read it%s", cfg.env.id, expert_dir(cfg.env.id, export_root), hint
        )
    else:
        with set_exploration_type(ExplorationType.DETERMINISTIC):
            summary["eval_return"] = evaluate(actor, eval_env, num_episodes=cfg.eval.episodes).mean_return
    write_summary(run.run_dir, summary)
    run.close()
    logger.info("summary: %s", summary)
    return summary


if __name__ == "__main__":
    run_cli(main)
