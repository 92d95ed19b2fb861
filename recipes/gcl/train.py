"""Guided Cost Learning (Finn, Levine & Abbeel 2016, arXiv:1603.00448) on the shipped expert demos, PPO or TRPO.

    python recipes/gcl/train.py                                   # Pendulum-v1, PPO, 150k env steps
    python recipes/gcl/train.py lcr_weight=0.1 mono_weight=0.1    # the paper's IOC regularisers
    python recipes/gcl/train.py policy_optimizer=trpo
    python recipes/gcl/train.py sampler=ilqr total_frames=60000   # Algorithm 1 with iLQR trajectory optimisation

Reads top to bottom: config → demos (validated; their env reward dropped) → one frozen observation normaliser
from the demos, shared by the agent's env and the demos → demo trajectories ``[N, H]`` → actor, critic, cost
network → the rough demo density ``d̂`` (BC) → ``D_samp`` (SampleBank) and the cost loss → the sampler's reward
``r = −c − α·log π`` (LearnedReward over CostReward) → checkpointer (restores in place on resume=true) → the
shared loop (:class:`~torchrl_irl.trainers.adversarial.AdversarialTrainer`: collect → GCL cost update
(Algorithm 2) → relabel → GAE → policy) → final deterministic evaluation on the env reward and the reward
correlation on held-out expert and random episodes → summary.json.

With ``sampler=ilqr`` the sampler is trajectory optimisation (:mod:`torchrl_irl.trainers.gcl_ilqr`): after
``d̂``, ``D_samp`` is a :class:`~torchrl_irl.trainers.gcl_controllers.ControllerBank` and each iteration plans
with iLQR on ``c_θ``, samples its linear-Gaussian controllers in the env and takes the same cost steps; the final
policy is the iLQR controller planned on the learned cost. Checkpoints hold the cost network and its optimiser,
the bank (every trajectory, controller set and density table), the sampler's warm start and noise generator, the
counters and the RNG states: ``resume=true`` continues bit for bit.
"""

from __future__ import annotations

if __name__ == "__main__":  # --help and bad overrides are answered before the heavy imports below
    from torchrl_irl.cli import preflight

    preflight(__file__)

import logging
import math
from pathlib import Path

import torch

from torchrl_irl.data import load_demo_source, num_episodes, select_episodes
from torchrl_irl.data.demos import EPISODE_KEY
from torchrl_irl.data.trajectories import TrajectoryAssembler, episodes_to_trajectories
from torchrl_irl.devices import cpu_only_device, resolve_device, to_device
from torchrl_irl.envs import NORM_KEY, env_horizon, episode_seed, make_env
from torchrl_irl.eval import score_from_metadata
from torchrl_irl.metrics import collect_random_transitions, reward_fn_from_module, reward_recovery
from torchrl_irl.objectives.gcl import GCLCostLoss
from torchrl_irl.rewards.artefact import build_reward_network, reward_network_spec
from torchrl_irl.rewards.cost import GCL_REWARD_KEY, CostReward
from torchrl_irl.rewards.transform import LearnedReward
from torchrl_irl.trainers import GeneratorState, RunContext, load_config, run_cli, seed_everything, write_summary
from torchrl_irl.trainers.adversarial_recipe import (
    RewardExport,
    finish_adversarial,
    make_actor_critic,
    prepare_demos,
    reward_model_action_args,
    run_adversarial,
    set_log_std,
)
from torchrl_irl.trainers.gcl import FitFlag, GCLCostUpdate, fit_demo_density
from torchrl_irl.trainers.gcl_controllers import STATE_KEY, ControllerBank
from torchrl_irl.trainers.gcl_ilqr import (
    GCLILQRState,
    ILQRSampler,
    LearnedCost,
    bc_rollout_guess,
    check_ilqr_env,
    evaluate_actor,
    evaluate_planner,
    ilqr_task,
    run_gcl_ilqr,
    state_from_observation,
    zeros_guess,
)
from torchrl_irl.trainers.gcl_samples import SampleBank

logger = logging.getLogger("recipes.gcl")


def main(argv: list[str] | None = None) -> dict:
    # -- config -------------------------------------------------------------------------------------------------
    argv = list(argv or [])
    cfg = load_config(Path(__file__).with_name("config.yaml"), argv)
    device = resolve_device(cfg.device)  # the learner's (policy, cost, D_samp's scoring); the envs step on the CPU
    for name in ("proposal", "demo_density", "init_policy"):
        allowed = {"proposal": ("mixture", "own"), "demo_density": ("bc", "sampler"), "init_policy": ("random", "bc")}
        if cfg[name] not in allowed[name]:
            raise ValueError(f"{name}: expected one of {allowed[name]}, got {cfg[name]!r}.")
    ilqr = cfg.sampler == "ilqr"
    if cfg.sampler not in (None, "ilqr"):
        raise ValueError(f"sampler: expected null (the policy_optimizer's PPO/TRPO) or 'ilqr', got {cfg.sampler!r}.")
    if ilqr:
        check_ilqr_env(cfg.env)  # before anything is loaded or written
        # the CPU only for now (the cost is expanded inside iLQR; MuJoCo derivatives): auto gives the CPU, cuda an error
        device = cpu_only_device(cfg.device, who="sampler=ilqr (iLQR on the learned cost, MuJoCo derivatives)")
        if (cfg.ilqr_init or "bc") not in ("bc", "zeros"):
            raise ValueError(f"ilqr_init: expected 'bc', 'zeros' or null (bc), got {cfg.ilqr_init!r}.")
    torch.set_num_threads(cfg.num_threads)
    seed_everything(cfg.seed)
    run = RunContext(cfg, "gcl")
    horizon = env_horizon(cfg.env, cfg.horizon)

    # -- demonstrations: first N episodes for training, the last heldout_demos for the reward metric only -------
    # shipped expert demos, or the user's own (demo_path=; meta None without metadata.json: raw-return scores)
    all_demos, meta = load_demo_source(cfg.env, demo_path=cfg.demo_path, root=cfg.demo_root)
    available = num_episodes(all_demos)
    if cfg.num_demos + cfg.heldout_demos > available:
        raise ValueError(
            f"num_demos ({cfg.num_demos}) + heldout_demos ({cfg.heldout_demos}) exceeds the {available} shipped "
            f"episodes of {cfg.env}; held-out episodes must never be trained on. Lower one of them."
        )
    demos = select_episodes(all_demos, cfg.num_demos)
    ids = torch.unique(all_demos[EPISODE_KEY])
    heldout = (
        all_demos[torch.isin(all_demos[EPISODE_KEY], ids[available - cfg.heldout_demos :])]
        if cfg.heldout_demos
        else None
    )
    probe_env = make_env(cfg.env)
    demos, obs_norm = prepare_demos(demos, cfg.env, probe_env, batch_size=cfg.demo_batch_size)
    demos = to_device(demos, device)  # once, validated and normalised on the CPU (obs_norm stays there, as the envs)

    # -- networks: policy, value function and cost read observation_norm ---------------------------------------
    action_spec = probe_env.action_spec_unbatched
    obs_dim = probe_env.observation_spec["observation"].shape[-1]
    actor, critic = make_actor_critic(cfg, action_spec, obs_dim, device=device)
    action_dim, num_discrete = reward_model_action_args(action_spec)
    cost_spec = reward_network_spec(
        "CostNetwork",
        obs_dim,
        action_dim,
        inputs=cfg.cost_inputs,
        head=cfg.cost_head,
        num_discrete_actions=num_discrete,
        hidden_sizes=list(cfg.cost_hidden_sizes),
        observation_key=NORM_KEY,
    )
    cost = to_device(build_reward_network(cost_spec), device)  # built from the spec it is exported with

    # -- demo density d̂ (BC) and, optionally, the initial sampler from demonstrations (Algorithm 1, line 1) -----
    density_fit = FitFlag()
    density = None
    if cfg.demo_density == "bc" or cfg.init_policy == "bc" or (ilqr and (cfg.ilqr_init or "bc") == "bc"):
        density = fit_demo_density(
            actor, demos, num_steps=cfg.demo_density_steps, batch_size=cfg.demo_density_batch_size, seed=cfg.seed + 3
        )
        density_fit.fitted = True
        if cfg.init_policy == "bc":
            actor.load_state_dict(density.state_dict())
    set_log_std(actor, cfg.init_log_std)

    if ilqr:
        return main_ilqr(cfg, run, argv, demos, obs_norm, heldout, meta, horizon, cost, cost_spec, density)

    # -- D_samp, the cost loss and Algorithm 2 ------------------------------------------------------------------
    traj_keys = list(dict.fromkeys([NORM_KEY, "action", *[k for k in cost.in_keys]]))
    demo_traj, _ = episodes_to_trajectories(demos, horizon, traj_keys, where=f"{cfg.env} demos")
    demo_traj = to_device(demo_traj, device)
    per_batch = max(cfg.frames_per_batch // horizon, 1) + cfg.num_envs
    bank = SampleBank(
        actor,
        demo_traj,
        proposal=cfg.proposal,
        demo_density=density if cfg.demo_density == "bc" else None,
        capacity=max(64, per_batch * math.ceil(cfg.total_frames / cfg.frames_per_batch)),
    )
    assembler = TrajectoryAssembler(horizon, traj_keys)
    cost_loss, cost_optim, cost_generator, cost_update = build_cost_update(cfg, cost, bank, assembler, device)
    policy_generator = torch.Generator().manual_seed(cfg.seed + 2)

    # -- the sampler's reward r = −c − α log π (+ the absorbing tail on terminations), advantages, policy step ---
    reward_view_kwargs = {
        "entropy_weight": cfg.entropy_weight,
        "horizon": horizon if cfg.allow_variable_horizon else None,
        "discount": cfg.gamma,
    }
    reward_view = to_device(CostReward(cost, **reward_view_kwargs), device)
    reward = LearnedReward(
        reward_view, form="f", in_key=GCL_REWARD_KEY, normalize=cfg.reward_normalize, clip=cfg.reward_clip
    )
    reward = to_device(reward, device)

    # -- the loop (Algorithm 1): collect from q_k → cost update (Algorithm 2) → relabel → GAE → q_{k+1} ---------
    components = {
        "cost": cost,
        "cost_optim": cost_optim,
        "reward_transform": reward,
        "sample_bank": bank,
        "assembler": assembler,
        "cost_generator": GeneratorState(cost_generator),
        "density_fit": density_fit,
    }
    if density is not None:
        components["demo_density"] = density
    result = run_adversarial(
        cfg,
        run,
        actor=actor,
        critic=critic,
        obs_norm=obs_norm,
        demos=demos,
        meta=meta,
        update=cost_update,
        reward=reward,
        policy_generator=policy_generator,
        components=components,
        # the carried-over steps belong to episodes the new collector does not continue
        on_torchrl_resume=assembler.reset,
        reward_export=RewardExport(
            reward_network_spec("CostReward", inner=cost_spec, **reward_view_kwargs),
            f"GCL reward −c({cfg.cost_inputs}) − α·log π (α={cfg.entropy_weight}) on {cfg.env}, seed {cfg.seed}",
        ),
    )

    # -- final evaluation (deterministic policy, env reward), reward recovery, summary ---------------------------
    recovery = cost_reward_recovery(cfg, cost, obs_norm, heldout, horizon)
    summary = finish_adversarial(
        cfg,
        run,
        "gcl",
        argv,
        demos,
        result,
        metrics={f"reward_recovery/{k}": v for k, v in recovery.items()},
        summary={
            "horizon": horizon,
            "lcr_weight": cfg.lcr_weight,
            "mono_weight": cfg.mono_weight,
            "proposal": cfg.proposal,
            "demo_density": cfg.demo_density,
            "entropy_weight": cfg.entropy_weight,
            "sample_trajectories": len(bank),
            "sampling_policies": bank.num_policies,
            "reward_correlation": recovery,
        },
    )
    logger.info("GCL reward correlation (pearson, all): %.3f", recovery.get("all/pearson", math.nan))
    return summary


def build_cost_update(cfg, cost, bank, assembler, device) -> tuple:
    """GCL's cost step from the recipe config, shared by both samplers: ``(loss, Adam, generator, update)``.

    ``assembler`` cuts the PPO sampler's batches into trajectories (``None``: the iLQR sampler adds whole ones);
    ``device`` is where the loss goes (``None``: left where ``cost`` is).
    """
    cost_loss = GCLCostLoss(
        cost,
        append_demos=cfg.append_demos,
        lcr_weight=cfg.lcr_weight,
        mono_weight=cfg.mono_weight,
        mono_offset=cfg.mono_offset,
    )
    if device is not None:
        to_device(cost_loss, device)
    cost_optim = torch.optim.Adam(cost_loss.parameters(), lr=cfg.cost_lr, weight_decay=cfg.cost_weight_decay)
    cost_generator = torch.Generator().manual_seed(cfg.seed + 1)
    cost_update = GCLCostUpdate(
        cost_loss,
        cost_optim,
        bank,
        assembler,
        num_updates=cfg.num_cost_updates,
        demo_batch_size=cfg.demo_batch_size,
        sample_batch_size=cfg.sample_batch_size,
        max_grad_norm=cfg.cost_max_grad_norm,
        generator=cost_generator,
    )
    return cost_loss, cost_optim, cost_generator, cost_update


def cost_reward_recovery(cfg, cost, obs_norm, heldout, horizon: int) -> dict[str, float]:
    """Pearson/Spearman of −c_θ vs the env reward on held-out expert and random episodes (never trained on)."""
    sources = {}
    if heldout is not None:
        sources["expert"] = obs_norm.apply(heldout.clone())
    if cfg.random_episodes:
        sources["random"] = obs_norm.apply(
            collect_random_transitions(cfg.env, cfg.random_episodes, seed=cfg.seed + 30_000)
        )
    if not sources:
        return {}
    absorbing = {}
    if cfg.allow_variable_horizon:  # episode returns over the same H steps as the cost loss's trajectories
        absorbing = {"absorbing_reward": -float(cost.absorbing_cost), "horizon": horizon}
    return reward_recovery(reward_fn_from_module(cost, "cost", transform=lambda c: -c), sources, **absorbing)


def main_ilqr(cfg, run, argv, demos, obs_norm, heldout, meta, horizon, cost, cost_spec, density) -> dict:
    """``sampler=ilqr``: Algorithm 1 with iLQR trajectory optimisation on c_θ (torchrl_irl.trainers.gcl_ilqr)."""
    # -- the dynamics source, the demos' simulator states, D_samp over controller sets --------------------------
    task = ilqr_task(cfg.env, horizon)
    demos.set(STATE_KEY, state_from_observation(cfg.env, demos["observation"]))
    traj_keys = list(dict.fromkeys([NORM_KEY, "action", STATE_KEY, *[k for k in cost.in_keys]]))
    demo_traj, _ = episodes_to_trajectories(demos, horizon, traj_keys, where=f"{cfg.env} demos")
    conditions = cfg.ilqr_conditions or 4
    per_condition = cfg.ilqr_samples_per_condition or 5
    iterations = math.ceil(cfg.total_frames / (conditions * per_condition * horizon))
    bank = ControllerBank(
        demo_traj,
        demo_density=density if cfg.demo_density == "bc" else None,
        capacity=max(64, conditions * per_condition * iterations),
    )
    cost_loss, cost_optim, cost_generator, cost_update = build_cost_update(cfg, cost, bank, None, None)

    # -- the sampler: iLQR from the conditions, warm-started; first controls from the demos (BC) or zeros --------
    def guess_for(t):
        return bc_rollout_guess(t, density, obs_norm) if (cfg.ilqr_init or "bc") == "bc" else zeros_guess(t)

    action_range = float((task.control_high - task.control_low).max())
    max_std = cfg.ilqr_max_std if cfg.ilqr_max_std is not None else 0.125 * action_range
    temperature = cfg.ilqr_temperature if cfg.ilqr_temperature is not None else 1.0
    ilqr_iterations = cfg.ilqr_iterations or 10
    for name, value in (("ilqr_max_std", max_std), ("ilqr_temperature", temperature)):
        if not value > 0:
            raise ValueError(f"{name}: expected > 0, got {value}.")
    sampler = ILQRSampler(
        task,
        [episode_seed(cfg.seed, i) for i in range(conditions)],
        guess_for(task),
        obs_norm,
        samples_per_condition=per_condition,
        iterations=ilqr_iterations,
        first_iterations=5 * ilqr_iterations,
        temperature=temperature,
        max_variance=max_std**2,
        generator=torch.Generator().manual_seed(cfg.seed + 2),
    )

    # -- references (true reward, evaluation seeds): BC alone, iLQR on the untrained cost and on the task cost -------
    eval_task = ilqr_task(cfg.env, env_horizon(cfg.env))
    seeds = [episode_seed(cfg.seed + 10_000, i) for i in range(cfg.final_eval_episodes)]
    eval_iterations = 5 * ilqr_iterations

    def plan_and_run():
        cost_now = LearnedCost(cost, eval_task.observation, obs_norm)
        return evaluate_planner(eval_task, cost_now, seeds, guess_for(eval_task), iterations=eval_iterations)[0]

    floors = {"untrained_cost_planner_return": float(plan_and_run().mean())}
    # where a failure lies: iLQR on the task's own cost from the same start (evaluation only, never learned on)
    true_plan = evaluate_planner(eval_task, eval_task.cost, seeds, guess_for(eval_task), iterations=eval_iterations)
    floors["true_cost_planner_return"] = float(true_plan[0].mean())
    if density is not None:
        floors["bc_policy_return"] = float(evaluate_actor(eval_task, density, obs_norm, seeds).mean())
    floors.update({k.replace("_return", "_score"): score_from_metadata(v, meta) for k, v in list(floors.items())})

    # -- checkpointer (restores everything above in place on resume=true; the references are of the untrained cost)
    state = GCLILQRState()
    components = {
        "cost": cost,
        "cost_optim": cost_optim,
        "cost_generator": GeneratorState(cost_generator),
        "controller_bank": bank,
        "ilqr_sampler": sampler,
        "loop": state,
    }
    if density is not None:
        components["demo_density"] = density
    ckpt = run.checkpointer(cfg.checkpoint_interval, **components)
    start_steps = state.env_steps

    # -- the loop (Algorithm 1): plan on c_θ → sample q_k in the env → D_samp ∪ D_traj → cost steps -------------
    try:  # a SIGTERM/SIGINT: the checkpoint after the current iteration, then GracefulStop
        run_gcl_ilqr(
            sampler,
            bank,
            cost_update,
            cost,
            total_frames=cfg.total_frames,
            allow_variable_horizon=cfg.allow_variable_horizon,
            log=run.log,
            progress=cfg.progress,
            state=state,
            checkpoint=ckpt.save,
        )
    finally:
        sampler.close()
    ckpt.save(state.env_steps, force=True)

    # -- final policy: the iLQR controller planned on the learned cost, run on the env reward -------------------
    returns = plan_and_run()
    score = score_from_metadata(float(returns.mean()), meta)
    recovery = cost_reward_recovery(cfg, cost, obs_norm, heldout, horizon)
    run.log(
        {
            "final/return": float(returns.mean()),
            "final/normalized_score": score,
            **{f"reward_recovery/{k}": v for k, v in recovery.items()},
        },
        state.env_steps,
    )
    summary = {
        "algo": "gcl",
        "env": cfg.env,
        "seed": cfg.seed,
        "sampler": "ilqr",
        "policy": "iLQR feedback controller planned on the learned cost through the model dynamics",
        "num_demos": cfg.num_demos,
        "demo_transitions": int(demos.shape[0]),
        "env_steps": state.env_steps,
        "env_steps_this_session": state.env_steps - start_steps,
        "model_steps": state.model_steps,
        "iterations": state.iteration,
        "ilqr_conditions": conditions,
        "ilqr_samples_per_condition": per_condition,
        "final_eval_return": float(returns.mean()),
        "final_eval_return_std": float(returns.std()),
        "final_eval_returns": returns.tolist(),
        "final_eval_episodes": cfg.final_eval_episodes,
        "normalized_score": score,
        "expert_return_mean": None if meta is None else meta["expert_return_mean"],
        "random_return_mean": None if meta is None else meta["random_return_mean"],
        "wall_time_s": state.wall_time_s,
        "horizon": horizon,
        "sample_trajectories": len(bank),
        "sampling_policies": bank.num_policies,
        "curve": [
            {
                k: h[k]
                for k in ("iteration", "env_steps", "ilqr/learned_cost", "train/episode_return", "cost/ess")
                if k in h
            }
            for h in state.history
        ],
        "reward_correlation": recovery,
        **floors,
        "command": "python recipes/gcl/train.py " + " ".join(argv),
    }
    write_summary(run.run_dir, summary)
    run.close()
    logger.info(
        "GCL (iLQR sampler) %s: return %.1f ± %.1f, normalised score %s, %d env steps in %.0f s",
        cfg.env,
        returns.mean(),
        returns.std(),
        "n/a" if score is None else f"{score:.3f}",
        state.env_steps,
        state.wall_time_s,
    )
    return summary


if __name__ == "__main__":
    run_cli(main)
