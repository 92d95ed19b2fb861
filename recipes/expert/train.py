"""Train an expert with TorchRL (SAC for continuous actions, PPO for discrete) and export it.

    python recipes/expert/train.py env=HalfCheetah-v5 total_frames=100000

Writes ``<export_dir>/<env-id>/`` with the policy weights, 25+ deterministic demonstration episodes (TED
memmap) and ``metadata.json`` (returns, versions, seed, frames, command, wall time). ``export_dir`` defaults to
the user's experts, which every recipe reads before the shipped ones (:func:`~torchrl_irl.data.assets_dir`:
``$TORCHRL_IRL_ASSETS``, else ``~/.local/share/torchrl_irl/experts`` or the platform's user data dir), whatever
the working directory, never the installed package; the root is logged at the end and kept in summary.json. Resumable: rerun with
``resume=true`` and it continues from the newest checkpoint (replay buffer, optimisers, RNG included).
"""

from __future__ import annotations

if __name__ == "__main__":  # --help and bad overrides are answered before the heavy imports below
    from torchrl_irl.cli import preflight

    preflight(__file__)

import copy
import logging
from pathlib import Path

import torch
from tensordict.nn import InteractionType
from torchrl.collectors import Collector
from torchrl.data import LazyTensorStorage, ReplayBuffer
from torchrl.envs import ExplorationType, set_exploration_type
from torchrl.objectives import ClipPPOLoss, SACLoss, SoftUpdate
from torchrl.objectives.value import GAE
from tqdm import tqdm

from torchrl_irl.data.experts import assets_dir, expert_dir, export_expert, resolve_export_root
from torchrl_irl.devices import resolve_device, to_device
from torchrl_irl.envs import make_env
from torchrl_irl.eval import evaluate
from torchrl_irl.networks import is_discrete, make_actor, make_qvalue, make_value
from torchrl_irl.trainers import RunContext, load_config, run_cli, seed_everything
from torchrl_irl.trainers.backprop_sac import WrittenOutSAC

logger = logging.getLogger("recipes.expert")


def main(argv: list[str]) -> dict:
    cfg = load_config(Path(__file__).with_name("config.yaml"), argv)
    if cfg.export:
        resolve_export_root(cfg.export_dir)  # an export_dir inside the installed package is refused before training
    device = resolve_device(cfg.device)  # the learner's; the envs step on the CPU
    torch.set_num_threads(cfg.num_threads)
    seed_everything(cfg.seed)
    env = make_env(cfg.env, seed=cfg.seed)
    eval_env = make_env(cfg.env, seed=cfg.seed + 10_000)
    obs_dim = env.observation_spec["observation"].shape[-1]
    algo = cfg.algo if cfg.algo != "auto" else ("ppo" if is_discrete(env.action_spec) else "sac")
    run = RunContext(cfg, f"expert-{algo}")
    hidden = tuple(cfg.hidden_sizes)
    actor_kwargs = {"hidden_sizes": hidden}
    actor = make_actor(env.action_spec, obs_dim, **actor_kwargs)
    progress = {"frames": 0, "updates": 0, "wall_time_s": 0.0}

    if algo == "sac":
        qvalue = make_qvalue(env.action_spec, obs_dim, hidden_sizes=hidden)
        with torch.no_grad():
            td = env.reset()
            actor(td)
            qvalue(td)
        actor, qvalue = to_device(actor, device), to_device(qvalue, device)
        loss = SACLoss(actor, qvalue, num_qvalue_nets=2, loss_function="l2", action_spec=env.action_spec)
        loss.make_value_estimator(gamma=cfg.gamma)
        loss = to_device(loss, device)
        target = SoftUpdate(loss, tau=cfg.tau)
        optim = torch.optim.Adam(loss.parameters(), lr=cfg.lr)
        buffer = ReplayBuffer(storage=LazyTensorStorage(cfg.buffer_size, device=device), batch_size=cfg.batch_size)
        components = {"loss": loss, "optim": optim, "replay_buffer": buffer, "progress": progress}
    else:
        critic = make_value(obs_dim, hidden_sizes=hidden)
        with torch.no_grad():
            td = env.reset()
            actor(td)
            critic(td)
        actor, critic = to_device(actor, device), to_device(critic, device)
        loss = ClipPPOLoss(
            actor, critic, clip_epsilon=cfg.clip_epsilon, entropy_coeff=cfg.ppo_entropy_coeff, normalize_advantage=True
        )
        loss = to_device(loss, device)
        gae = to_device(GAE(gamma=cfg.gamma, lmbda=cfg.gae_lambda, value_network=critic, average_gae=False), device)
        optim = torch.optim.Adam(loss.parameters(), lr=cfg.ppo_lr)
        components = {"loss": loss, "optim": optim, "progress": progress}
    ckpt = run.checkpointer(cfg.checkpoint_interval, **components)
    fast_sac = None  # the written-out SACLoss step (same parameters, optimiser state and targets: checkpoints match)
    if algo == "sac" and cfg.sac_fast_path:
        reason = WrittenOutSAC.unsupported(loss, optim, target)
        if reason is None:
            fast_sac = WrittenOutSAC(loss, optim, target)
        else:
            logger.info("sac_fast_path: the written-out SAC step is off (%s); stepping SACLoss.", reason)
    wall_before = progress.get("wall_time_s", 0.0)  # accumulated over resumed runs
    remaining = cfg.total_frames - progress["frames"]
    pbar = tqdm(total=cfg.total_frames, initial=progress["frames"], desc=f"{algo} {cfg.env}")
    if remaining > 0:
        fpb = cfg.frames_per_batch if algo == "sac" else cfg.ppo_frames_per_batch
        collector = Collector(
            env,
            actor,
            frames_per_batch=fpb,
            total_frames=remaining,
            init_random_frames=max(0, cfg.init_random_frames - progress["frames"]) if algo == "sac" else None,
            exploration_type=InteractionType.RANDOM,
            auto_register_policy_transforms=False,
            # off the CPU: the policy and the stored batch on the learner's device, the env on the CPU
            **(
                {} if device.type == "cpu" else {"policy_device": device, "env_device": "cpu", "storing_device": device}
            ),
        )
        next_eval = (progress["frames"] // cfg.eval_interval + 1) * cfg.eval_interval
        for batch in collector:
            n = batch.numel()
            progress["frames"] += n
            pbar.update(n)
            metrics = {}
            done_mask = batch["next", "done"].squeeze(-1)
            if done_mask.any():
                metrics["train/episode_return"] = batch["next", "episode_reward"][done_mask].mean().item()
            if algo == "sac":
                buffer.extend(batch.reshape(-1))
                if progress["frames"] >= cfg.init_random_frames:
                    for _ in range(int(n * cfg.utd_ratio)):
                        if fast_sac is not None:
                            out = fast_sac.step(buffer.sample())
                            progress["updates"] += 1
                            continue
                        out = loss(buffer.sample())
                        total = out["loss_actor"] + out["loss_qvalue"] + out["loss_alpha"]
                        optim.zero_grad(set_to_none=True)
                        total.backward()
                        optim.step()
                        target.step()
                        progress["updates"] += 1
                    metrics.update({k: out[k].item() for k in ("loss_actor", "loss_qvalue", "alpha", "entropy")})
            else:
                for _ in range(cfg.ppo_epochs):
                    with torch.no_grad():
                        gae(batch)
                    flat = batch.reshape(-1)
                    for idx in torch.randperm(flat.numel()).split(cfg.ppo_minibatch_size):
                        out = loss(flat[idx])
                        total = out["loss_objective"] + out["loss_critic"] + out["loss_entropy"]
                        optim.zero_grad(set_to_none=True)
                        total.backward()
                        torch.nn.utils.clip_grad_norm_(loss.parameters(), 0.5)
                        optim.step()
                        progress["updates"] += 1
                collector.update_policy_weights_()
            if progress["frames"] >= next_eval:
                next_eval += cfg.eval_interval
                res = evaluate(actor, eval_env, num_episodes=3)
                metrics["eval/return"] = res.mean_return
                pbar.set_postfix(eval=f"{res.mean_return:.0f}")
                logger.info("frames=%d eval return %.1f", progress["frames"], res.mean_return)
            run.log(metrics, step=progress["frames"])
            progress["wall_time_s"] = wall_before + run.elapsed()
            ckpt.save(progress["frames"])
        collector.shutdown()
    pbar.close()
    progress["wall_time_s"] = wall_before + run.elapsed()
    ckpt.save(progress["frames"], force=True)
    summary = {"env": cfg.env, "algo": algo, "frames": progress["frames"], "wall_time_s": progress["wall_time_s"]}
    if cfg.export:
        # the root the recipes read unless told otherwise (demo_root=): never a path relative to the working dir
        export_root = Path(cfg.export_dir) if cfg.export_dir else assets_dir()
        meta = export_expert(
            cfg.env,
            actor if device.type == "cpu" else copy.deepcopy(actor).to("cpu"),  # CPU weights, CPU demo rollouts
            arch={"hidden_sizes": list(hidden), "in_key": "observation"},
            export_dir=export_root,
            seed=cfg.seed,
            frames=progress["frames"],
            wall_time_s=progress["wall_time_s"],
            # the command that reproduces the run: where it logged and whether it was resumed do not matter
            command="python recipes/expert/train.py "
            + " ".join(a for a in argv if not a.startswith(("resume=", "log_dir=", "checkpoint_dir="))),
            algo=algo,
            eval_episodes=cfg.eval_episodes,
            num_demo_episodes=cfg.num_demo_episodes,
        )
        summary.update(
            {
                "expert_return_mean": meta["expert_return_mean"],
                "random_return_mean": meta["random_return_mean"],
                "export_root": str(export_root.resolve()),
            }
        )
        hint = "" if export_root.resolve() == assets_dir().resolve() else f" (pass demo_root={export_root.resolve()})"
        logger.info(
            "expert for %s exported to %s: the recipes read it%s", cfg.env, expert_dir(cfg.env, export_root), hint
        )
    else:
        with set_exploration_type(ExplorationType.DETERMINISTIC):
            summary["eval_return"] = evaluate(actor, eval_env, num_episodes=cfg.eval_episodes).mean_return
    from torchrl_irl.trainers import write_summary

    write_summary(run.run_dir, summary)
    run.close()
    logger.info("summary: %s", summary)
    return summary


if __name__ == "__main__":
    run_cli(main)
