"""DAC (Kostrikov et al. 2019, arXiv:1809.02925): GAIL's (or AIRL's) discriminator with an off-policy learner on a
replay: TorchRL's SACLoss on continuous actions, soft Q-learning on discrete ones.

    python recipes/dac/train.py                                   # Pendulum-v1, 12k env steps
    python recipes/dac/train.py env=InvertedPendulum-v5           # terminations: absorbing states
    python recipes/dac/train.py env=CartPole-v1                   # discrete actions: soft Q-learning
    python recipes/dac/train.py env=dm_control/cartpole-swingup   # collector=auto: TorchRL's Collector
    python recipes/dac/train.py discriminator=airl state_only=true # AIRL's D; its reward g(s) transfers
    python recipes/dac/train.py env=HalfCheetah-v5 num_demos=4 total_frames=300000 buffer_size=300000 eval_interval=10000

Reads top to bottom: config → demos (validated; their env reward dropped; one frozen observation normaliser) → the
demos as replay rows (absorbing entries after terminations) → actor and twin Q (discrete actions: one Q-network,
the policy softmax(Q/alpha)), discriminator → learned reward (the replay's sample-time transform: every sampled
batch is priced by the discriminator as it is then) → SACLoss (discrete: SoftQLoss) + SoftUpdate, discriminator
loss → collector (lean for gymnasium, TorchRL's for dm-control) → :class:`~torchrl_irl.trainers.dac.DACTrainer` (collect → replay
→ discriminator step → SAC step) → final deterministic evaluation on the env reward → summary.json, and the learned
reward as an artefact (``<run dir>/reward``). AIRL's discriminator and why the learner is trained on its ``f``:
:mod:`torchrl_irl.trainers.dac`.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from torchrl_irl.config import DataConfig, EnvConfig, EvalConfig, RunConfig, group
from torchrl_irl.config.dac import DACDiscriminatorConfig, StopConfig
from torchrl_irl.config.offpolicy import OffPolicyCollectorConfig, SACConfig


@dataclass
class Config:
    env: EnvConfig = group(EnvConfig, id="Pendulum-v1")
    data: DataConfig = group(DataConfig, num_demos=4)
    collector: OffPolicyCollectorConfig = field(default_factory=OffPolicyCollectorConfig)
    sac: SACConfig = field(default_factory=SACConfig)
    reward_model: DACDiscriminatorConfig = field(default_factory=DACDiscriminatorConfig)
    eval: EvalConfig = group(EvalConfig, interval=2000, episodes=5, final_episodes=10)
    stop: StopConfig = field(default_factory=StopConfig)
    run: RunConfig = group(RunConfig, checkpoint_interval=2000)


if __name__ == "__main__":  # --help and bad overrides are answered before the heavy imports below
    from torchrl_irl.cli import preflight

    preflight(Config, prog="python recipes/dac/train.py")

import logging

from torchrl_irl.config import load
from torchrl_irl.devices import to_device
from torchrl_irl.envs import NORM_KEY, ObsNormStats
from torchrl_irl.eval import BatchedEvaluator, score_from_metadata
from torchrl_irl.networks import is_discrete, make_actor
from torchrl_irl.trainers import GeneratorState, RunContext, run_cli, write_summary
from torchrl_irl.trainers.base import TrainerHooks
from torchrl_irl.trainers.builders import build_offpolicy_collector, reward_model_action_args
from torchrl_irl.trainers.dac import (
    DACRewardExport,
    DACTrainer,
    StopAtScore,
    check_same_obs_norm,
    dac_reward_description,
    dac_reward_probe,
)
from torchrl_irl.trainers.dac_builders import check_dac_inputs, make_dac_discriminator, make_sac_update
from torchrl_irl.trainers.dac_data import dac_transitions, make_agent_replay, make_dac_qvalue, uniform_random_actor
from torchrl_irl.trainers.offpolicy import make_soft_q_qvalue, make_soft_q_update, soft_q_actor
from torchrl_irl.trainers.recipe_builders import final_scores, load_demos, start_run
from torchrl_irl.trainers.sqil import uniform_discrete_actor

logger = logging.getLogger("recipes.dac")


def main(argv: list[str] | None = None) -> dict:
    # -- config and run directory --------------------------------------------------------------------------------
    argv = list(argv or [])
    cfg = load(Config, argv)
    env_id, seed, sac, rm = cfg.env.id, cfg.env.seed, cfg.sac, cfg.reward_model
    device = start_run(cfg.run, seed)  # the learner's; the envs step and the replay is stored on the CPU
    run = RunContext(cfg, "dac")

    # -- demonstrations: first N episodes, validated, env reward dropped; as replay rows with absorbing entries --
    data = load_demos(cfg.data, env_id, seed, batch_size=rm.batch_size)
    demos, obs_norm, meta = data.transitions, data.obs_norm, data.meta
    action_spec = data.probe_env.action_spec_unbatched
    check_dac_inputs(env_id, action_spec, meta=meta, stop_at_score=cfg.stop.at_score, learner=sac)
    expert = to_device(dac_transitions(demos, absorbing=rm.absorbing_state), device)  # once, built on the CPU

    # -- networks: policy on observation_norm; twin Q and discriminator on [observation_norm, absorbing] -------
    # (discrete actions: one Q(observation_dac, ·) and the policy softmax(Q/soft_q_alpha) over its weights)
    obs_dim, discrete = data.probe_env.observation_spec["observation"].shape[-1], is_discrete(action_spec)
    hidden = tuple(sac.hidden_sizes)
    if discrete:
        qvalue = make_soft_q_qvalue(action_spec, obs_dim, hidden_sizes=hidden, device=device)
        actor = soft_q_actor(qvalue, action_spec, alpha=sac.soft_q_alpha)
    else:
        actor = make_actor(action_spec, obs_dim, hidden_sizes=hidden, activation=sac.activation, in_key=NORM_KEY)
        actor = to_device(actor, device)
        qvalue = to_device(make_dac_qvalue(obs_dim, action_spec.shape[-1], hidden_sizes=hidden), device)

    # -- losses and updates: the discriminator (replay vs demos; its reward prices every replay sample), learner -
    action_dim, num_discrete = reward_model_action_args(action_spec)  # a discrete action: its one-hot vector
    disc = make_dac_discriminator(
        rm, gamma=sac.gamma, obs_dim=obs_dim, action_dim=action_dim, actor=actor, expert=expert, seed=seed,
        num_discrete_actions=num_discrete, device=device,
    )  # fmt: skip
    replay = make_agent_replay(sac.buffer_size, sac.batch_size, disc.reward)  # on the CPU; priced on the device
    if discrete:
        learner, learner_parts = make_soft_q_update(
            qvalue, replay, gamma=sac.gamma, tau=sac.tau, lr=sac.lr, alpha=sac.soft_q_alpha, device=device
        )
        warmup = uniform_discrete_actor(action_spec)
    else:
        sac_loss, sac_optim, learner = make_sac_update(sac, actor, qvalue, action_spec, replay, device=device)
        learner_parts = {"sac_loss": sac_loss, "sac_optim": sac_optim, "sac_update": learner}
        warmup = uniform_random_actor(action_spec)
    described, refused = dac_reward_description(
        rm.kind, env_id, seed, rm.state_only, rm.inputs, rm.reward_form, "soft Q-learning" if discrete else "SAC"
    )
    export = DACRewardExport(disc.reward, disc.spec, described, dac_reward_probe(demos), refused_forms=refused)

    # -- collector, evaluation, the trainer and its checkpoints (replay included: a bitwise resume) ------------
    c = cfg.collector
    collector = build_offpolicy_collector(
        c.kind, env_id, actor, num_envs=c.num_envs, frames_per_batch=c.frames_per_batch, total_frames=c.total_frames,
        obs_norm=obs_norm, seed=seed, device=device,
    )  # fmt: skip
    evaluator = BatchedEvaluator(env_id, obs_norm=obs_norm)

    def evaluate() -> dict[str, float]:
        res = evaluator(actor, num_episodes=cfg.eval.episodes, seed=seed + 10_000)
        score = {} if meta is None else {"eval/normalized_score": score_from_metadata(res.mean_return, meta)}
        return {"eval/return": res.mean_return, **score}

    stop = [] if cfg.stop.at_score is None else [StopAtScore(cfg.stop.at_score, cfg.stop.patience)]
    hooks = TrainerHooks(evaluate, cfg.eval.interval, run.log, callbacks=stop, progress=cfg.run.progress)
    trainer = DACTrainer(
        collector, replay=replay, discriminator_update=disc.update, sac_update=learner, actor=actor,
        warmup_actor=to_device(warmup, device), init_random_frames=c.init_random_frames,
        utd_ratio=sac.utd_ratio, discriminator_every=rm.every, discriminator_batch_size=rm.batch_size,
        absorbing=rm.absorbing_state, allow_variable_horizon=rm.allow_variable_horizon, device=device, hooks=hooks,
    )  # fmt: skip
    saved_norm = ObsNormStats.from_state_dict(obs_norm.state_dict())
    parts = {**learner_parts, "discriminator": disc.network, "discriminator_optim": disc.optim}
    parts |= {"discriminator_generator": GeneratorState(disc.generator)}
    parts |= {"replay_buffer": replay, "discriminator_update": disc.update}
    ckpt = run.checkpointer(
        cfg.run.checkpoint_interval, **parts, collector=collector, obs_norm=saved_norm, state=trainer
    )  # fmt: skip
    check_same_obs_norm(saved_norm, obs_norm)
    frames_at_start = trainer.state.step

    def write_reward(frames: int) -> None:
        export.write(run.run_dir, frames, obs_norm=obs_norm, env_id=env_id, absorbing=rm.absorbing_state)

    def checkpoint(step: int) -> None:  # the reward artefact beside each checkpoint
        if ckpt.save(step) is not None:
            write_reward(step)

    trainer.hooks.checkpoint = checkpoint
    result = trainer.train()
    collector.shutdown()
    ckpt.save(result.steps, force=True)
    write_reward(result.steps)

    # -- the final policy on the env's true reward; summary.json ------------------------------------------------
    final = evaluator(actor, num_episodes=cfg.eval.final_episodes, seed=seed + 20_000)
    evaluator.close()
    scores = final_scores(final, meta, cfg.eval.final_episodes)
    run.log({"final/return": final.mean_return, "final/normalized_score": scores["normalized_score"]}, result.steps)
    st = trainer.state
    summary = {
        "algo": "dac", "env": env_id, "seed": seed, "learner": "soft_q" if discrete else "sac",
        "num_demos": cfg.data.num_demos,
        "demo_transitions": int(demos.shape[0]), "env_steps": result.steps,
        "env_steps_this_session": result.steps - frames_at_start, "sac_steps": st.sac_steps,
        "discriminator_steps": st.discriminator_steps, "absorbing_entries": st.absorbing_entries, **scores,
        "eval_curve": result.eval_curve, "stop_at_score": cfg.stop.at_score,
        "stopped_at_target": result.stopped_early == StopAtScore.reason, "wall_time_s": result.wall_time_s,
        "env_steps_per_s": result.steps / max(result.wall_time_s, 1e-9), "saw_termination": st.saw_termination,
        "absorbing_state": rm.absorbing_state, "discriminator": rm.kind, "state_only": rm.state_only,
        "command": "python recipes/dac/train.py " + " ".join(argv),
    }  # fmt: skip
    write_summary(run.run_dir, summary)
    run.close()
    score = scores["normalized_score"]
    shown = "n/a" if score is None else f"{score:.3f}"
    logger.info("DAC %s: return %.1f ± %.1f, normalised score %s, %d env steps, %d %s steps in %.0f s",
                env_id, final.mean_return, final.std_return, shown, result.steps, st.sac_steps,
                "soft-Q" if discrete else "SAC", result.wall_time_s)  # fmt: skip
    return summary


if __name__ == "__main__":
    run_cli(main)
