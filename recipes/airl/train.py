"""AIRL (Fu, Luo & Levine 2018, arXiv:1710.11248) on the shipped expert demonstrations, with PPO or TRPO.

    python recipes/airl/train.py                                  # Pendulum-v1, TRPO
    python recipes/airl/train.py policy_optimizer=ppo state_only=true
    python recipes/airl/train.py env=HalfCheetah-v5 num_demos=25 gamma=0.99 max_kl=0.01 total_frames=3000000

The discriminator is D = exp f / (exp f + π(a|s)) with f = g(s[,a]) + γ·h(s') − h(s) (h(s') zeroed on
termination only); the policy's reward is the logit f − log π(a|s) (entropy-regularised RL). The unshaped
reward g (for transfer, ``state_only=true``) is saved with the rest in the checkpoint (``reward_network``).

Reads top to bottom: config → demos (validated; their env reward dropped) → one frozen observation normaliser
from the demos, shared by the agent's env and the demos → actor, critic, AIRL reward network → losses → learned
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
from torchrl_irl.objectives.airl import AIRLDiscriminatorLoss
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

logger = logging.getLogger("recipes.airl")


def main(argv: list[str] | None = None) -> dict:
    # -- config -------------------------------------------------------------------------------------------------
    argv = list(argv or [])
    cfg = load_config(Path(__file__).with_name("config.yaml"), argv)
    device = resolve_device(cfg.device)  # the learner's; the envs step on the CPU
    torch.set_num_threads(cfg.num_threads)
    seed_everything(cfg.seed)
    run = RunContext(cfg, "airl")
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

    # -- networks: the policy, the value function and the reward network read observation_norm -----------------
    action_spec = probe_env.action_spec_unbatched
    obs_dim = probe_env.observation_spec["observation"].shape[-1]
    actor, critic = make_actor_critic(cfg, action_spec, obs_dim, device=device)
    set_log_std(actor, cfg.init_log_std)
    action_dim, num_discrete = reward_model_action_args(action_spec)
    reward_spec = reward_network_spec(
        "AIRLRewardNet",
        obs_dim,
        action_dim,
        discount=cfg.gamma,
        state_only=cfg.state_only,
        num_discrete_actions=num_discrete,
        g_hidden_sizes=list(cfg.g_hidden_sizes),
        h_hidden_sizes=list(cfg.h_hidden_sizes),
        observation_key=NORM_KEY,
    )
    reward_net = to_device(build_reward_network(reward_spec), device)  # built from the spec it is exported with

    # -- the discriminator's loss and update, and the learned reward -------------------------------------------
    disc_generator = torch.Generator().manual_seed(cfg.seed + 1)
    policy_generator = torch.Generator().manual_seed(cfg.seed + 2)
    disc_loss = AIRLDiscriminatorLoss(
        reward_net,
        actor,
        action_bound_eps=cfg.action_bound_eps,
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
    # The policy's reward is the discriminator's logit f − log π(a|s), log π recomputed with the current actor.
    reward = to_device(
        LearnedReward(
            reward_net,
            form="airl",
            actor=actor,
            action_bound_eps=cfg.action_bound_eps,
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
            "reward_network": reward_net,
            "discriminator_optim": disc_optim,
            "discriminator_update": disc_update,
            "reward_transform": reward,
            "discriminator_generator": GeneratorState(disc_generator),
        },
        reward_export=RewardExport(
            reward_spec,
            f"AIRL reward f = g({'s' if cfg.state_only else 's,a'}) + γh(s') − h(s) on {cfg.env}, trained form 'airl' "
            f"(f − log π; form 'g' is the transferable part), seed {cfg.seed}",
        ),
    )
    return finish_adversarial(
        cfg,
        run,
        "airl",
        argv,
        demos,
        result,
        summary={"state_only": cfg.state_only, "absorbing_state": absorbing is not None},
    )


if __name__ == "__main__":
    run_cli(main)
