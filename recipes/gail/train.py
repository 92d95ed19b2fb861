"""GAIL (Ho & Ermon 2016, arXiv:1606.03476) on the shipped expert demonstrations, with TRPO or PPO.

    python recipes/gail/train.py                        # Pendulum-v1, TRPO: ~1 min on 2 cores (score: README, "What each default command gives")
    python recipes/gail/train.py policy_optimizer=ppo   # TorchRL's ClipPPOLoss
    python recipes/gail/train.py env=HalfCheetah-v5 num_demos=25 gamma=0.99 max_kl=0.01 total_frames=3000000

Reads top to bottom: config → demos (validated; their env reward dropped) → one frozen observation normaliser
from the demos, shared by the agent's env and the demos → actor, critic, discriminator → losses → learned
reward → checkpointer (restores in place on resume=true) → the adversarial loop
(:class:`~torchrl_irl.trainers.adversarial.AdversarialTrainer`: collect → discriminator → relabel → GAE →
policy) → final deterministic evaluation on the env reward → summary.json.
"""

from __future__ import annotations

if __name__ == "__main__":  # --help and bad overrides are answered before the heavy imports below
    from torchrl_irl.cli import preflight

    preflight(__file__)

import logging
from pathlib import Path

import torch

from torchrl_irl.data import load_demo_source, select_episodes, subsample
from torchrl_irl.devices import resolve_device, to_device
from torchrl_irl.envs import NORM_KEY, make_env
from torchrl_irl.objectives.gail import GAILDiscriminatorLoss
from torchrl_irl.rewards.artefact import build_reward_network, reward_network_spec
from torchrl_irl.rewards.transform import LearnedReward
from torchrl_irl.trainers import GeneratorState, RunContext, load_config, run_cli, seed_everything
from torchrl_irl.trainers.adversarial_recipe import (
    RewardExport,
    finish_adversarial,
    make_absorbing_state,
    make_actor_critic,
    prepare_demos,
    reward_model_action_args,
    run_adversarial,
    set_log_std,
)
from torchrl_irl.trainers.updates import DiscriminatorUpdate

logger = logging.getLogger("recipes.gail")


def main(argv: list[str] | None = None) -> dict:
    # -- config -------------------------------------------------------------------------------------------------
    argv = list(argv or [])
    cfg = load_config(Path(__file__).with_name("config.yaml"), argv)
    device = resolve_device(cfg.device)  # the learner's; the envs step on the CPU
    torch.set_num_threads(cfg.num_threads)
    seed_everything(cfg.seed)
    run = RunContext(cfg, "gail")
    # shipped expert demos, or the user's own (demo_path=; meta None without metadata.json: raw-return scores)
    all_demos, meta = load_demo_source(cfg.env, demo_path=cfg.demo_path, root=cfg.demo_root)

    # -- demonstrations: first N episodes, validated; the expert's env reward is dropped, never read ------------
    demos = select_episodes(all_demos, cfg.num_demos)
    # None unless allow_variable_horizon and absorbing_state
    absorbing = to_device(make_absorbing_state(cfg, demos), device)
    demos = subsample(demos, cfg.subsample_every, generator=torch.Generator().manual_seed(cfg.seed))
    probe_env = make_env(cfg.env)
    demos, obs_norm = prepare_demos(
        demos, cfg.env, probe_env, batch_size=cfg.discriminator_batch_size, subsampled=cfg.subsample_every > 1
    )
    demos = to_device(demos, device)  # once, validated and normalised on the CPU (obs_norm stays there, as the envs)

    # -- networks: the policy, the value function and the discriminator read observation_norm -------------------
    action_spec = probe_env.action_spec_unbatched
    obs_dim = probe_env.observation_spec["observation"].shape[-1]
    actor, critic = make_actor_critic(cfg, action_spec, obs_dim, device=device)
    set_log_std(actor, cfg.init_log_std)
    action_dim, num_discrete = reward_model_action_args(action_spec)
    disc_spec = reward_network_spec(
        "make_discriminator",
        obs_dim,
        action_dim,
        inputs=cfg.discriminator_inputs,
        num_discrete_actions=num_discrete,
        hidden_sizes=list(cfg.discriminator_hidden_sizes),
        observation_key=NORM_KEY,
    )
    discriminator = to_device(build_reward_network(disc_spec), device)  # built from the spec it is exported with

    # -- the discriminator's loss and update, and the learned reward -------------------------------------------
    disc_generator = torch.Generator().manual_seed(cfg.seed + 1)
    policy_generator = torch.Generator().manual_seed(cfg.seed + 2)
    disc_loss = GAILDiscriminatorLoss(
        discriminator,
        expert_batch_size=cfg.discriminator_batch_size,
        agent_batch_size=cfg.discriminator_batch_size,
        gradient_penalty_coeff=cfg.gradient_penalty_coeff,
        entropy_coeff=cfg.discriminator_entropy_coeff,
        generator=disc_generator,
    )
    to_device(disc_loss, device)  # its own buffers beside the networks
    disc_optim = torch.optim.Adam(disc_loss.parameters(), lr=cfg.discriminator_lr)
    disc_update = DiscriminatorUpdate(
        disc_loss, disc_optim, expert=demos, num_updates=cfg.num_discriminator_updates, absorbing=absorbing
    )
    reward = to_device(
        LearnedReward(
            discriminator,
            form=cfg.reward_form,
            normalize=cfg.reward_normalize,
            clip=cfg.reward_clip,
            absorbing=absorbing,
        ),
        device,
    )

    # -- the shared loop: collect → discriminator → relabel → GAE → policy; then the final evaluation ---------
    result = run_adversarial(
        cfg,
        run,
        actor=actor,
        critic=critic,
        obs_norm=obs_norm,
        demos=demos,
        meta=meta,
        update=disc_update,
        reward=reward,
        policy_generator=policy_generator,
        components={
            "discriminator": discriminator,
            "discriminator_optim": disc_optim,
            "discriminator_update": disc_update,
            "reward_transform": reward,
            "discriminator_generator": GeneratorState(disc_generator),
        },
        reward_export=RewardExport(
            disc_spec,
            f"GAIL discriminator D({cfg.discriminator_inputs}) on {cfg.env}, reward form {cfg.reward_form!r} "
            f"(gail: -log(1-D)), seed {cfg.seed}",
        ),
    )
    return finish_adversarial(cfg, run, "gail", argv, demos, result, summary={"absorbing_state": absorbing is not None})


if __name__ == "__main__":
    run_cli(main)
