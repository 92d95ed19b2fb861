"""DAC (Kostrikov et al. 2019, arXiv:1809.02925): GAIL's (or AIRL's) discriminator with TorchRL's SACLoss on a replay.

    python recipes/dac/train.py                                   # Pendulum-v1, 12k env steps
    python recipes/dac/train.py env=InvertedPendulum-v5           # terminations: absorbing states
    python recipes/dac/train.py discriminator=airl state_only=true # AIRL's D; its reward g(s) transfers
    python recipes/dac/train.py env=HalfCheetah-v5 num_demos=4 total_frames=300000 buffer_size=300000 eval_interval=10000

Reads top to bottom: config → demos (validated; their env reward dropped) → one frozen observation normaliser
from the demos → the demos as replay rows (absorbing entries after terminations) → actor, twin Q, discriminator
→ learned reward (the replay's sample-time transform: every sampled batch is priced by the discriminator as it is
then) → SACLoss + SoftUpdate, discriminator loss → the off-policy loop
(:class:`~torchrl_irl.trainers.dac.DACTrainer`: collect → replay → discriminator step → SAC step) → final
deterministic evaluation on the env reward → summary.json, and the learned reward as an artefact
(``<run dir>/reward``, :meth:`~torchrl_irl.rewards.transform.LearnedReward.from_run`; ``recipes/reward_transfer``).

``discriminator=airl`` (Fu, Luo & Levine 2018, arXiv:1710.11248): ``D = exp f / (exp f + π(a|s))`` with
``f = g(s[,a]) + γ·h(s') − h(s)`` (:class:`~torchrl_irl.rewards.networks.AIRLRewardNet` on ``observation_dac``,
γ = ``gamma``). ``log π(a|s)`` is the *live* SAC policy's, recomputed by
:class:`~torchrl_irl.objectives.airl.AIRLDiscriminatorLoss` for every discriminator batch -- the replay sample
and the expert rows alike -- never stored at collection. The absorbing state ``s_a`` is a state of the reward
network like any other: the transition into it is priced ``g(s,a) + γ·h(s_a) − h(s)`` (``terminated`` is cleared,
the episode goes on in ``s_a``) and the self-loop ``g(s_a, 0) − (1 − γ)·h(s_a)``; the policy makes no decision in
``s_a`` (its one action has probability 1), so ``log π := 0`` on absorbing rows and their logit is ``f``.

SAC's reward under AIRL is ``f`` alone, not ``f − log π``: AIRL's policy objective is
``E[Σ γᵗ (log D − log(1 − D))] = E[Σ γᵗ (f − log π)]``, i.e. ``f`` under maximum-entropy RL with temperature 1
(Fu et al. 2018, §4-5), and SAC already is that RL -- its soft Q-target and actor loss add ``−α log π`` for every
step. Feeding it ``f − log π`` would count the entropy twice (temperature 1 + α). With α learned (``alpha_init``,
TorchRL's target entropy) the temperature is tuned rather than fixed at 1.

Why a recipe of its own rather than ``policy_optimizer=sac`` in the GAIL/AIRL recipes: the on-policy loop relabels
each collected batch once and runs GAE; here nothing is relabelled at collection, the reward is computed per
sampled batch, the critic is a twin Q with targets, the discriminator's agent side is the replay, and terminations
become absorbing *transitions* rather than the closed-form correction of
:class:`~torchrl_irl.rewards.absorbing.AbsorbingState`. Sharing one config would leave a dozen keys of each
optimiser dead under the other.
"""

from __future__ import annotations

if __name__ == "__main__":  # --help and bad overrides are answered before the heavy imports below
    from torchrl_irl.cli import preflight

    preflight(__file__)

import logging
from pathlib import Path

import torch
from torchrl.objectives import SACLoss, SoftUpdate

from torchrl_irl.data import load_demo_source, select_episodes, subsample
from torchrl_irl.devices import resolve_device, to_device
from torchrl_irl.envs import NORM_KEY, make_env
from torchrl_irl.networks import is_discrete, make_actor
from torchrl_irl.objectives.airl import AIRLDiscriminatorLoss
from torchrl_irl.objectives.gail import GAILDiscriminatorLoss
from torchrl_irl.rewards.artefact import build_reward_network, reward_network_spec
from torchrl_irl.rewards.networks import LOGITS_KEY
from torchrl_irl.rewards.transform import LearnedReward
from torchrl_irl.trainers import GeneratorState, RunContext, load_config, run_cli, seed_everything
from torchrl_irl.trainers.adversarial_recipe import prepare_demos
from torchrl_irl.trainers.dac import DACRewardExport, dac_reward_probe, run_dac
from torchrl_irl.trainers.dac_data import (
    ABSORBING_KEY,
    DAC_OBS_KEY,
    dac_transitions,
    make_agent_replay,
    make_dac_qvalue,
    uniform_random_actor,
)
from torchrl_irl.trainers.updates import DiscriminatorUpdate
from torchrl_irl.trainers.updates_sac import SACUpdate

logger = logging.getLogger("recipes.dac")


def main(argv: list[str] | None = None) -> dict:
    # -- config -------------------------------------------------------------------------------------------------
    argv = list(argv or [])
    cfg = load_config(Path(__file__).with_name("config.yaml"), argv)
    device = resolve_device(cfg.device)  # the learner's; the envs step and the replay is stored on the CPU
    torch.set_num_threads(cfg.num_threads)
    seed_everything(cfg.seed)
    run = RunContext(cfg, "dac")
    all_demos, meta = load_demo_source(cfg.env, demo_path=cfg.demo_path, root=cfg.demo_root)

    # -- demonstrations: first N episodes, validated, env reward dropped; as replay rows with absorbing entries --
    demos = select_episodes(all_demos, cfg.num_demos)
    demos = subsample(demos, cfg.subsample_every, generator=torch.Generator().manual_seed(cfg.seed))
    probe_env = make_env(cfg.env)
    action_spec = probe_env.action_spec_unbatched
    if is_discrete(action_spec):
        raise ValueError(f"dac: SAC needs continuous actions, {cfg.env} has {type(action_spec).__name__} actions.")
    demos, obs_norm = prepare_demos(
        demos, cfg.env, probe_env, batch_size=cfg.discriminator_batch_size, subsampled=cfg.subsample_every > 1
    )
    expert = to_device(dac_transitions(demos, absorbing=cfg.absorbing_state), device)  # once, built on the CPU

    # -- networks: policy on observation_norm; twin Q and discriminator on [observation_norm, absorbing] -------
    obs_dim = probe_env.observation_spec["observation"].shape[-1]
    action_dim = action_spec.shape[-1]
    hidden = tuple(cfg.hidden_sizes)
    actor = to_device(
        make_actor(action_spec, obs_dim, hidden_sizes=hidden, activation=cfg.activation, in_key=NORM_KEY), device
    )
    qvalue = to_device(make_dac_qvalue(obs_dim, action_dim, hidden_sizes=hidden), device)
    airl = cfg.discriminator == "airl"
    if airl:
        if cfg.reward_form != "logit":
            raise ValueError(
                f"reward_form={cfg.reward_form!r}: the forms of reward_form are GAIL's; with discriminator=airl "
                "SAC's reward is AIRL's f (recipe docstring). Leave reward_form at its default (logit)."
            )
        disc_spec = reward_network_spec(
            "AIRLRewardNet",
            obs_dim + 1,
            action_dim,
            discount=cfg.gamma,
            state_only=cfg.state_only,
            g_hidden_sizes=list(cfg.g_hidden_sizes),
            h_hidden_sizes=list(cfg.h_hidden_sizes),
            observation_key=DAC_OBS_KEY,
        )
    else:
        disc_spec = reward_network_spec(
            "make_discriminator",
            obs_dim + 1,
            action_dim,
            inputs=cfg.discriminator_inputs,
            hidden_sizes=list(cfg.discriminator_hidden_sizes),
            observation_key=DAC_OBS_KEY,
        )
    discriminator = to_device(build_reward_network(disc_spec), device)

    # -- the learned reward, applied to every sampled batch; the replay it prices ------------------------------
    # DAC's reward log D - log(1 - D) is the logit itself: LearnedReward's identity form on the logit. AIRL: f.
    if airl:
        form, in_key = "f", None
    else:
        form, in_key = ("f", LOGITS_KEY) if cfg.reward_form == "logit" else (cfg.reward_form, None)
    reward = to_device(LearnedReward(discriminator, form=form, in_key=in_key, normalize="none"), device)
    # the replay is stored on the CPU; LearnedReward moves each sample to the discriminator's device as it prices it
    replay = make_agent_replay(cfg.buffer_size, cfg.batch_size, reward)

    # -- losses and updates: discriminator (replay vs demos, gradient penalty), SAC ----------------------------
    disc_generator = torch.Generator().manual_seed(cfg.seed + 1)
    common = {
        "expert_batch_size": cfg.discriminator_batch_size,
        "agent_batch_size": None,  # the replay sample is already uniform
        "gradient_penalty_coeff": cfg.gradient_penalty_coeff,
        "entropy_coeff": cfg.discriminator_entropy_coeff,
        "generator": disc_generator,
        # the penalty's smoothness prior covers real states: the absorbing rows and indicator stay out of it
        "penalty_skip_key": ABSORBING_KEY,
        "penalty_indicator_key": DAC_OBS_KEY,
    }
    if airl:  # log π of the live actor, recomputed per batch on both sides; 0 in the absorbing state
        disc_loss = AIRLDiscriminatorLoss(
            discriminator, actor, action_bound_eps=cfg.action_bound_eps, no_policy_key=ABSORBING_KEY, **common
        )
    else:
        disc_loss = GAILDiscriminatorLoss(discriminator, **common)
    to_device(disc_loss, device)  # its own buffers beside the networks
    disc_optim = torch.optim.Adam(disc_loss.parameters(), lr=cfg.discriminator_lr)
    disc_update = DiscriminatorUpdate(disc_loss, disc_optim, expert=expert, num_updates=1)
    sac_loss = SACLoss(
        actor,
        qvalue,
        num_qvalue_nets=2,
        loss_function="l2",
        alpha_init=cfg.alpha_init,
        action_spec=action_spec,
        reduction="none",  # per-row losses: absorbing rows are masked out of the actor loss
        scalar_output_mode="exclude",
    )
    sac_loss.make_value_estimator(gamma=cfg.gamma)
    to_device(sac_loss, device)  # log-alpha, target entropy, the target networks and the estimator's buffers
    target = SoftUpdate(sac_loss, tau=cfg.tau)
    sac_optim = torch.optim.Adam(sac_loss.parameters(), lr=cfg.lr)
    sac_update = SACUpdate(sac_loss, sac_optim, target, replay, fast_path=cfg.sac_fast_path)

    # -- the learned reward as an artefact at each checkpoint and at the end (LearnedReward.from_run) -----------
    if airl:
        g_of = "s" if cfg.state_only else "s,a"
        described = (
            f"DAC-AIRL reward f = g({g_of}) + γh(s') − h(s) on {cfg.env}, SAC trained on f (form 'g' is the "
            f"transferable part), seed {cfg.seed}"
        )
        refused = {
            "airl": "this DAC run trained SAC on AIRL's f (SAC adds its own −α log π); f − log π would count the "
            "policy's entropy twice. Use form 'f' (the training reward) or 'g' (the transferable part), with "
            "entropy_alpha > 0 in recipes/reward_transfer for MaxEnt RL."
        }
    else:
        described = (
            f"DAC reward (GAIL discriminator, {cfg.discriminator_inputs}, form {cfg.reward_form}) on {cfg.env}, "
            f"seed {cfg.seed}"
        )
        refused = {}
    export = DACRewardExport(reward, disc_spec, described, dac_reward_probe(demos), refused_forms=refused)

    # -- the off-policy loop, then the final evaluation ---------------------------------------------------------
    return run_dac(
        cfg,
        run,
        argv,
        actor=actor,
        warmup_actor=to_device(uniform_random_actor(action_spec), device),
        obs_norm=obs_norm,
        meta=meta,
        replay=replay,
        discriminator_update=disc_update,
        sac_update=sac_update,
        demo_transitions=int(demos.shape[0]),
        components={
            "sac_loss": sac_loss,
            "sac_optim": sac_optim,
            "discriminator": discriminator,
            "discriminator_optim": disc_optim,
            "discriminator_generator": GeneratorState(disc_generator),
        },
        reward_export=export,
    )


if __name__ == "__main__":
    run_cli(main)
