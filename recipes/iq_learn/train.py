"""IQ-Learn (inverse soft-Q learning, Garg et al. 2021, arXiv:2106.12142) from the shipped expert demonstrations.

    python recipes/iq_learn/train.py env=CartPole-v1 num_demos=1  # offline, 3000 gradient steps
    python recipes/iq_learn/train.py env=Pendulum-v1 num_demos=10 online=true value_loss=value regularizer=all alpha=0.05 num_steps=5000

Discrete actions (CartPole) learn a soft-Q function whose policy is ``softmax(Q/α)``; continuous ones (Pendulum)
add a SAC-style actor trained against the IQ critic. Offline (``online=false``) trains on the demonstrations alone
(``value_loss=value_expert``); online adds an agent replay filled by TorchRL's ``Collector`` (``value_loss=value``,
``regularizer=all``, the paper's online setting). Reads top to bottom: config → demos → networks → loss → collector
and replay (online) → trainer → final evaluation on the env's reward → summary.json. Every run exports the
recovered reward ``Q(s,a) − γ(1 − terminated)V(s')`` to ``<run>/reward/`` (``LearnedReward.from_run``; continuous
actions: ``V`` from the Q-network and the actor on fixed draws, torchrl_irl.rewards.soft_q.SoftQActorReward).

Measured (tests/recipes/iq_learn/test_iq_learn_learning.py): offline CartPole, 1 demo, 300 gradient steps: 1.0 on
seeds 0/1/2; online Pendulum, 10 demos, 15000 frames: 1.04/0.99/0.96. Offline Pendulum from 1 demo stays near
random (0.08 at 3000 gradient steps, seed 0) with every lever tried (value_loss=v0, no target network, alpha=0.001,
bc_coef 0.1-100, wider networks), below BC from the same demo: docs/algorithms/iq_learn.md, "Offline continuous
control"; benchmarks/iq_learn.py has the one-demo table (online and offline, Pendulum and CartPole, beside BC).
"""

from __future__ import annotations

from dataclasses import dataclass, field

from torchrl_irl.config import DataConfig, EnvConfig, EvalConfig, RunConfig, group
from torchrl_irl.config.iq_learn import IQConfig, IQOnlineConfig


@dataclass
class Config:
    env: EnvConfig = group(EnvConfig, id="CartPole-v1")
    data: DataConfig = group(DataConfig, num_demos=1)
    iq: IQConfig = field(default_factory=IQConfig)
    agent: IQOnlineConfig = field(default_factory=IQOnlineConfig)
    eval: EvalConfig = group(EvalConfig, interval=1000)
    run: RunConfig = group(RunConfig, checkpoint_interval=1000)


if __name__ == "__main__":  # --help and bad overrides are answered before the heavy imports below
    from torchrl_irl.cli import preflight

    preflight(Config, prog="python recipes/iq_learn/train.py")

import logging

import torch
from tensordict.nn import InteractionType
from torchrl.collectors import Collector
from torchrl.data import LazyTensorStorage, ReplayBuffer
from torchrl.objectives import SoftUpdate

from torchrl_irl.config import load
from torchrl_irl.data import load_demo_source, select_episodes, subsample, validate_demos
from torchrl_irl.data.validate import time_limit
from torchrl_irl.devices import to_device
from torchrl_irl.envs import make_env
from torchrl_irl.eval import RAW_RETURN_NOTE, BatchedEvaluator, score_from_metadata
from torchrl_irl.expert_quality import expert_caveat
from torchrl_irl.objectives import IQLearnLoss
from torchrl_irl.trainers import GeneratorState, RunContext, run_cli, write_summary
from torchrl_irl.trainers.base import TrainerHooks
from torchrl_irl.trainers.iq_learn import (
    IQLearnTrainer,
    IQLearnUpdate,
    export_iq_reward,
    iq_learn_networks,
    iq_optimizer,
)
from torchrl_irl.trainers.recipe_builders import start_run

logger = logging.getLogger("recipes.iq_learn")


def main(argv: list[str] | None = None) -> dict:
    # -- config and run directory --------------------------------------------------------------------------------
    cfg = load(Config, argv or [])
    device = start_run(cfg.run, cfg.env.seed)  # the learner's; the envs step on the CPU
    run = RunContext(cfg, "iq_learn")
    c = cfg.iq

    # -- demonstrations: first N episodes, validated against the env; their reward is dropped -------------------
    all_demos, meta = load_demo_source(cfg.env.id, demo_path=cfg.data.demo_path, root=cfg.data.demo_root)
    gen = torch.Generator().manual_seed(cfg.env.seed)
    demos = subsample(select_episodes(all_demos, cfg.data.num_demos), cfg.data.subsample_every, generator=gen)
    probe_env = make_env(cfg.env.id)
    check = {"env": probe_env, "max_episode_steps": time_limit(cfg.env.id), "batch_size": c.batch_size, "batch_key": "batch_size"}
    demos = validate_demos(demos, source=f"{cfg.env.id} demos", **check)
    demos = to_device(demos.exclude(("next", "reward")), device)

    # -- networks: a soft-Q function (discrete) or a Q-function and a SAC-style actor (continuous) ---------------
    obs_dim = probe_env.observation_spec["observation"].shape[-1]
    nets = iq_learn_networks(probe_env.action_spec, obs_dim, hidden_sizes=c.hidden_sizes, gamma=c.gamma, alpha=c.alpha)
    to_device(nets.reward, device)  # in place: the exportable reward holds the Q-network (and the actor)
    qvalue, policy = nets.qvalue, nets.policy
    # policy: discrete: softmax(Q/alpha) over the Q-network's own weights (no copy); continuous: the SAC-style actor

    # -- the IQ-Learn loss, its optimiser (one parameter group per network) and target update -------------------
    loss = IQLearnLoss(
        qvalue,
        nets.actor,
        gamma=c.gamma,
        alpha=c.alpha,
        value_loss=c.value_loss,
        regularizer=c.regularizer,
        regularizer_alpha=c.regularizer_alpha,
        use_target_network=c.use_target_network,
        bc_coef=c.bc_coef,  # refused for discrete actions (no actor to clone into)
    )
    loss = to_device(loss, device)
    optim = iq_optimizer(loss, critic_lr=c.critic_lr, actor_lr=c.actor_lr)
    target = SoftUpdate(loss, tau=c.tau) if c.use_target_network else None
    update = IQLearnUpdate(loss, optim, target, fast_path=c.fast_path)  # continuous: written out, tested equal

    # -- online only: the agent replay and TorchRL's Collector (built for the frames left after a resume) -------
    replay = make_collector = None
    if c.online:
        replay = ReplayBuffer(storage=LazyTensorStorage(cfg.agent.buffer_size), batch_size=c.batch_size)

        def make_collector(remaining: int) -> Collector:
            return Collector(
                make_env(cfg.env.id, seed=cfg.env.seed),
                policy,
                frames_per_batch=cfg.agent.frames_per_batch,
                total_frames=remaining,
                exploration_type=InteractionType.RANDOM,
                auto_register_policy_transforms=False,
                **({} if device.type == "cpu" else {"policy_device": device, "env_device": "cpu"}),
            )

    # -- evaluation, checkpoints, the trainer ------------------------------------------------------------------
    evaluator = BatchedEvaluator(cfg.env.id)  # all episodes in lock-step, deterministic (argmax Q / tanh(mean))

    def evaluate() -> dict[str, float]:
        res = evaluator(policy, num_episodes=cfg.eval.episodes, seed=cfg.env.seed + 1000)
        return {"eval/return": res.mean_return, "eval/normalized_score": score_from_metadata(res.mean_return, meta)}

    trainer = IQLearnTrainer(
        update,
        demos,
        num_steps=c.num_steps,
        batch_size=c.batch_size,
        generator=gen,
        log_interval=c.log_interval,
        make_collector=make_collector,
        agent_replay=replay,
        init_random_frames=cfg.agent.init_random_frames,
        utd_ratio=cfg.agent.utd_ratio,
        hooks=TrainerHooks(evaluate=evaluate, eval_interval=cfg.eval.interval, log=run.log, progress=cfg.run.progress),
    )
    parts = {"loss": loss, "optim": optim, "state": trainer, "sampler": GeneratorState(gen)}
    ckpt = run.checkpointer(cfg.run.checkpoint_interval, **parts, **({"replay": replay} if replay is not None else {}))
    trainer.hooks.checkpoint = ckpt.save
    result = trainer.train()
    ckpt.save(result.steps, force=True)
    reward_dir = export_iq_reward(run.run_dir, nets, demos, env_id=cfg.env.id, steps=result.steps, seed=cfg.env.seed)

    # -- the final policy on the env's true reward; summary.json ------------------------------------------------
    res = evaluator(policy, num_episodes=cfg.eval.final_episodes, seed=cfg.env.seed + 2000)
    evaluator.close()
    score = score_from_metadata(res.mean_return, meta)
    run.log({"final/return": res.mean_return, "final/normalized_score": score}, result.steps)
    summary = {
        "algo": "iq_learn", "env": cfg.env.id, "seed": cfg.env.seed, "online": c.online,
        "num_demos": cfg.data.num_demos, "demo_transitions": int(demos.shape[0]), "steps": result.steps,
        "gradient_steps": result.extras["gradient_steps"], "skipped_steps": result.extras["skipped_steps"],
        "final_return_mean": res.mean_return, "final_return_std": res.std_return, "normalized_score": score,
        "expert_note": expert_caveat(meta),  # an expert that had not converged, or unknown
        "expert_return_mean": meta["expert_return_mean"] if meta is not None else None,
        "random_return_mean": meta["random_return_mean"] if meta is not None else None,
        "env_steps": result.steps if c.online else 0,  # offline IQ-Learn never steps the env while learning
        "eval_curve": result.eval_curve, "wall_time_s": run.elapsed(), "demo_path": cfg.data.demo_path,
        "reward_dir": None if reward_dir is None else str(reward_dir),
    }  # fmt: skip
    if score is None:
        summary["score_note"] = RAW_RETURN_NOTE
    write_summary(run.run_dir, summary)
    run.close()
    shown = "n/a (raw return)" if score is None else f"{score:.3f}"
    logger.info(
        "IQ-Learn %s: return %.1f ± %.1f, normalised score %s", cfg.env.id, res.mean_return, res.std_return, shown
    )
    return summary


if __name__ == "__main__":
    run_cli(main)
