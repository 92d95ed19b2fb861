"""Tabular inverse RL on grid worlds: MaxEnt, causal MaxEnt, Deep MaxEnt IRL and apprenticeship learning.

    python recipes/maxent/train.py                                  # Deep MaxEnt, 32x32 objectworld
    python recipes/maxent/train.py algo=linear features=discrete num_demos=16

Reads top to bottom: config -> world (FiniteMDP with its true reward, used only for the expert and for
evaluation) -> expert demonstrations -> learner -> iterations (one exact backward + forward pass each;
TensorBoard, checkpoints, EVD every ``eval_interval``) -> final metrics -> heat maps -> summary.json.

Writes into ``<log_dir>/<run_name>/``: TensorBoard events, ``checkpoints/``, ``summary.json`` (EVD, reward
correlation, iterations, wall time, ...), ``learned_reward.pt``, ``rewards.png`` (true vs learned reward
heat maps and the demos' state visitation) and ``evd_curve.png``.
"""

from __future__ import annotations

if __name__ == "__main__":  # --help and bad overrides are answered before the heavy imports below
    from torchrl_irl.cli import preflight

    preflight(__file__)

import importlib.util
import logging
from pathlib import Path

import torch
from omegaconf import DictConfig
from tensordict import TensorDict
from tqdm import tqdm

from torchrl_irl.devices import resolve_device, to_device
from torchrl_irl.rewards.artefact import REWARD_DIR, build_reward_network, export_reward, reward_network_spec
from torchrl_irl.rewards.heatmap import colour_image
from torchrl_irl.rewards.transform import LearnedReward
from torchrl_irl.tabular import (
    DeepReward,
    FiniteMDP,
    MaxEntIRL,
    ProjectionApprenticeship,
    binaryworld,
    demo_visitation,
    expected_value_difference,
    feature_expectation_distance,
    gridworld,
    objectworld,
    optimal_value,
    reward_correlation,
    sample_trajectories,
    soft_value_iteration,
    uniform_policy,
    value_iteration,
)
from torchrl_irl.trainers import RunContext, load_config, run_cli, seed_everything, write_summary

logger = logging.getLogger("recipes.maxent")

ALGOS = ("linear", "causal", "deep", "apprenticeship")
WORLDS = {"objectworld": ("continuous", "discrete"), "gridworld": ("onehot", "coordinates"), "binaryworld": None}


def check_config(cfg: DictConfig) -> None:
    if cfg.algo not in ALGOS:
        raise ValueError(f"algo: expected one of {ALGOS}, got {cfg.algo!r}. Fix: e.g. algo=deep.")
    if cfg.env not in WORLDS:
        raise ValueError(
            f"env: expected one of {tuple(WORLDS)} (the world), got {cfg.env!r}. Fix: e.g. env=objectworld."
        )
    allowed = WORLDS[cfg.env]
    if allowed is not None and cfg.features not in allowed:
        raise ValueError(f"features: {cfg.env} supports {allowed}, got {cfg.features!r}. Fix: features={allowed[0]}.")
    resolve_device(cfg.device)  # every algo: the DP (and Deep MaxEnt's reward model) on the device
    if cfg.dtype not in ("float64", "float32"):
        raise ValueError(f"dtype: expected float64 or float32, got {cfg.dtype!r}.")
    for key in ("num_iterations", "num_demos", "eval_interval", "checkpoint_interval"):
        if int(cfg[key]) < (0 if key == "num_iterations" else 1):
            raise ValueError(f"{key}: expected a positive int, got {cfg[key]!r}.")
    if cfg.expert not in ("optimal", "soft"):
        raise ValueError(f"expert: expected optimal or soft, got {cfg.expert!r}.")


def make_world(cfg: DictConfig) -> FiniteMDP:
    common = {
        "wind": cfg.wind,
        "horizon": cfg.horizon,
        "discount": cfg.discount,
        "dtype": getattr(torch, cfg.dtype),
    }
    if cfg.env == "objectworld":
        return objectworld(
            cfg.grid_size,
            num_objects=cfg.num_objects,
            num_colours=cfg.num_colours,
            features=cfg.features,
            seed=cfg.seed,
            **common,
        )
    if cfg.env == "binaryworld":
        return binaryworld(cfg.grid_size, seed=cfg.seed, **common)
    return gridworld(cfg.grid_size, features=cfg.features, **common)


def make_learner(
    cfg: DictConfig, mdp: FiniteMDP, demos, *, demo_mdp: FiniteMDP | None = None
) -> MaxEntIRL | ProjectionApprenticeship:
    """The learner on ``mdp`` (on the run's device); ``demo_mdp``: the CPU MDP the demos are summarised on."""
    if cfg.algo == "apprenticeship":
        mu_expert = demos.feature_expectations(mdp if demo_mdp is None else demo_mdp)  # moved to mdp's device
        return ProjectionApprenticeship(mdp, mu_expert, epsilon=cfg.epsilon)
    if cfg.algo == "deep":
        net = DeepReward.for_mdp(mdp, tuple(cfg.hidden_sizes))
        return MaxEntIRL(
            mdp,
            net,
            variant=cfg.deep_variant,
            lr=cfg.deep_lr,
            weight_decay=cfg.weight_decay,
            reward_l2=cfg.reward_l2,
            start=cfg.start,
        )
    variant = "maxent" if cfg.algo == "linear" else "causal"
    return MaxEntIRL(mdp, variant=variant, lr=cfg.lr, start=cfg.start)


def learned_policy(mdp: FiniteMDP, learner) -> tuple[torch.Tensor, dict]:
    """The learned reward table and how EVD scores it (greedy policy of the reward, or the A&N mixture)."""
    if isinstance(learner, ProjectionApprenticeship):
        res = learner.result()  # evaluated on the CPU copy of the MDP
        how = {"policy": [p.cpu() for p in res.policies], "mixture_weights": res.mixture_weights.cpu()}
        return res.reward.cpu(), how
    reward = learner.reward().cpu()  # evaluated on the CPU copy of the MDP
    return reward, {"learned_reward": reward}


def evaluate(mdp: FiniteMDP, reward: torch.Tensor, how: dict) -> dict[str, float]:
    evd = expected_value_difference(mdp, mdp.reward, **how)
    return {"evd": evd, "reward_correlation": reward_correlation(mdp.reward, reward)}


def plot_rewards(mdp: FiniteMDP, true_reward, learned_reward, demo_states, path: Path, title: str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.colors import PowerNorm

    h, w = mdp.grid_shape
    corr = reward_correlation(true_reward, learned_reward)
    panels = [
        ("true reward", true_reward, "RdBu_r"),
        (f"learned reward (corr {corr:.2f})", learned_reward, "RdBu_r"),
        ("demo state visitation", demo_states, "viridis"),
    ]
    fig, axes = plt.subplots(1, 3, figsize=(13.5, 4.6), constrained_layout=True)
    for ax, (name, values, cmap) in zip(axes, panels, strict=True):
        grid = values.detach().double().reshape(h, w)
        if cmap == "RdBu_r":
            # centred so that 0 is white; limits at the 99th percentile of |r| so a few extreme cells of a
            # learned reward do not wash out the rest (those cells saturate)
            lim = float(torch.quantile(grid.abs().reshape(-1), 0.99)) or float(grid.abs().max()) or 1.0
            im = ax.imshow(grid.numpy(), cmap=cmap, vmin=-lim, vmax=lim, interpolation="nearest")
        else:  # square-root scale: demos pile up where the expert stays
            im = ax.imshow(grid.numpy(), cmap=cmap, norm=PowerNorm(0.5), interpolation="nearest")
        ax.set_title(name)
        ax.set_xticks([])
        ax.set_yticks([])
        fig.colorbar(im, ax=ax, shrink=0.85)
    if mdp.info.get("world") == "objectworld":
        cells = mdp.info["object_cells"]
        colours = ["tab:orange", "tab:green", "tab:purple", "tab:brown", "tab:pink"]
        outer = [colours[c % len(colours)] for c in mdp.info["outer_colours"].tolist()]
        inner = [colours[c % len(colours)] for c in mdp.info["inner_colours"].tolist()]
        axes[0].scatter(cells % w, cells // w, s=max(4.0, 900.0 / w), c=inner, edgecolors=outer, linewidths=1.5)
        axes[0].set_xlabel("objects: ring = outer colour, dot = inner colour\n(orange = colour 0, green = colour 1)")
    fig.suptitle(title)
    fig.savefig(path, dpi=110)
    plt.close(fig)


def plot_curve(history: list[list[float]], path: Path, title: str, baseline: float) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.ticker import NullFormatter, ScalarFormatter

    fig, ax = plt.subplots(figsize=(5.5, 3.6), constrained_layout=True)
    if history:
        its, evds = zip(*history, strict=True)
        ax.plot(its, evds, marker="o", label="learned")
    ax.axhline(baseline, color="grey", ls="--", label="uniform random policy")
    ax.set_yscale("log")
    ax.yaxis.set_major_formatter(ScalarFormatter())
    ax.yaxis.set_minor_formatter(NullFormatter())
    ax.set_xlabel("iteration")
    ax.set_ylabel("expected value difference")
    ax.set_title(title)
    ax.legend()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def export_table_reward(cfg: DictConfig, run: RunContext, mdp: FiniteMDP, reward: torch.Tensor, iteration: int):
    """Export the learned state reward as ``<run dir>/reward`` (``LearnedReward.from_run`` reads it on a
    :class:`~torchrl_irl.tabular.FiniteMDPEnv`: ``form="g"`` on the ``state`` key)."""
    reward = reward.detach().reshape(-1).to(torch.float32)
    if reward.numel() != mdp.num_states:
        logger.warning(
            "reward export skipped: a per-state reward (%d) was expected, got %d", mdp.num_states, reward.numel()
        )
        return
    spec = reward_network_spec("StateRewardTable", mdp.num_states)
    table = build_reward_network(spec)
    with torch.no_grad():
        table.table.copy_(reward)
    probe = TensorDict({"state": torch.arange(mdp.num_states)}, batch_size=[mdp.num_states])
    export_reward(
        run.run_dir / REWARD_DIR,
        LearnedReward(table, form="g"),
        network_spec=spec,
        description=f"{cfg.algo} MaxEnt-family reward r(s) on {cfg.env} {cfg.grid_size}x{cfg.grid_size}, "
        f"{cfg.num_demos} demos, iteration {iteration}",
        probe=probe,
        env_id=cfg.env,
        frames=iteration,
    )


def main(argv: list[str] | None = None) -> dict:
    cfg = load_config(Path(__file__).with_name("config.yaml"), argv)
    check_config(cfg)
    torch.set_num_threads(cfg.num_threads)
    seed_everything(cfg.seed)

    # World and expert. The true reward makes the expert and scores the result; the learner never reads it.
    mdp = make_world(cfg)
    if cfg.expert == "optimal":
        expert = value_iteration(mdp, mdp.reward).policy
    else:
        expert = soft_value_iteration(mdp, mdp.reward).policy
    demo_gen = torch.Generator().manual_seed(cfg.seed + 1)  # own stream: demos do not depend on the global RNG
    demos = sample_trajectories(mdp, expert, cfg.num_demos, generator=demo_gen).validate_for(mdp)
    logger.info("%s: %s; %d demos of %d steps", cfg.env, mdp, cfg.num_demos, demos.length)

    run = RunContext(cfg, f"maxent-{cfg.algo}")
    # the learner's MDP: on the device (built, sampled and validated on the CPU, evaluated there too)
    device = resolve_device(cfg.device)
    learner = make_learner(cfg, mdp if device.type == "cpu" else mdp.to(device=device), demos, demo_mdp=mdp)
    progress = {"iteration": 0, "evd_history": []}
    if isinstance(learner, MaxEntIRL):
        components = {"reward_model": learner.reward_model, "optimizer": learner.optimizer, "progress": progress}
    else:
        components = {"learner": learner, "progress": progress}
    ckpt = run.checkpointer(cfg.checkpoint_interval, **components)
    if isinstance(learner, MaxEntIRL):
        learner.iteration = progress["iteration"]
        demo_stats = to_device(demo_visitation(mdp, demos), device)
        start = to_device(demos.start_distribution(mdp) if learner.start == "demos" else None, device)

    # Iterations: one exact backward pass (soft value iteration) + forward pass (visitation) + update each.
    pbar = tqdm(
        total=cfg.num_iterations,
        initial=min(progress["iteration"], cfg.num_iterations),
        desc=f"{cfg.algo} {cfg.env} {cfg.grid_size}x{cfg.grid_size}",
        disable=not cfg.progress,
    )
    iter_time = 0.0
    start_iteration = progress["iteration"]
    if start_iteration == 0:  # the starting point of the EVD curve
        ev0 = evaluate(mdp, *learned_policy(mdp, learner))
        progress["evd_history"].append([0, ev0["evd"]])
        run.log({f"eval/{k}": v for k, v in ev0.items()}, step=0)
    while progress["iteration"] < cfg.num_iterations:
        t0 = run.elapsed()
        if isinstance(learner, MaxEntIRL):
            diag = learner.step(demo_stats, start)
        else:
            if learner.converged:
                logger.info("apprenticeship converged (margin %.3g <= epsilon)", learner.margins[-1])
                break
            diag = learner.step()
        iter_time += run.elapsed() - t0
        progress["iteration"] += 1
        it = progress["iteration"]
        metrics = {f"train/{k}": v for k, v in diag.items()}
        if it % cfg.eval_interval == 0 or it == cfg.num_iterations:
            reward, how = learned_policy(mdp, learner)
            ev = evaluate(mdp, reward, how)
            progress["evd_history"].append([it, ev["evd"]])
            metrics.update({f"eval/{k}": v for k, v in ev.items()})
            pbar.set_postfix(evd=f"{ev['evd']:.3f}")
        run.log(metrics, step=it)
        pbar.update(1)
        if ckpt.save(it) is not None:
            export_table_reward(cfg, run, mdp, learned_policy(mdp, learner)[0], it)
    pbar.close()
    ckpt.save(progress["iteration"], force=True)

    # Final evaluation against the true reward.
    reward, how = learned_policy(mdp, learner)
    ev = evaluate(mdp, reward, how)
    if isinstance(learner, MaxEntIRL):
        greedy = value_iteration(mdp, reward).policy
        fe_dist = feature_expectation_distance(mdp, greedy, demos.feature_expectations(mdp))
    else:
        fe_dist = float((learner.mu_expert - learner.mu_bar).norm())
    expert_value = optimal_value(mdp, mdp.reward)
    evd_uniform = expected_value_difference(mdp, mdp.reward, policy=uniform_policy(mdp))
    done = progress["iteration"] - start_iteration
    summary = {
        "env": cfg.env,
        "algo": cfg.algo,
        "grid_size": cfg.grid_size,
        "num_states": mdp.num_states,
        "horizon": mdp.horizon,
        "num_demos": cfg.num_demos,
        "features": cfg.features if cfg.env != "binaryworld" else "neighbourhood",
        "iterations": progress["iteration"],
        "resumed_from_iteration": start_iteration,
        "evd": ev["evd"],
        "reward_correlation": ev["reward_correlation"],
        "feature_expectation_distance": fe_dist,
        "optimal_value": expert_value,
        "learned_value": expert_value - ev["evd"],
        "evd_uniform_policy": evd_uniform,
        "seconds_per_iteration": iter_time / done if done else None,
        "wall_time_s": run.elapsed(),
        "seed": cfg.seed,
    }
    if isinstance(learner, ProjectionApprenticeship):
        summary["margins"] = learner.margins
        summary["mixture_size"] = len(learner.policies)

    torch.save(reward.detach().cpu(), run.run_dir / "learned_reward.pt")
    export_table_reward(cfg, run, mdp, reward, progress["iteration"])
    if mdp.grid_shape is not None and reward.numel() == mdp.num_states:  # pictures in TensorBoard (no matplotlib)
        h, w = mdp.grid_shape
        writer = run.logger.experiment
        writer.add_image("reward/heatmap", colour_image(reward.detach().reshape(h, w)), progress["iteration"])
        writer.add_image("reward/heatmap_true", colour_image(mdp.reward.reshape(h, w)), progress["iteration"])
    title = f"{cfg.algo} on {cfg.env} {cfg.grid_size}x{cfg.grid_size}, {cfg.num_demos} demos: EVD {ev['evd']:.3f}"
    if importlib.util.find_spec("matplotlib") is None:  # the core install has no plotting
        logger.warning("matplotlib is not installed: rewards.png and evd_curve.png skipped (pip install matplotlib).")
    else:
        plot_rewards(mdp, mdp.reward, reward, demos.state_visitation(mdp), run.run_dir / "rewards.png", title)
        plot_curve(progress["evd_history"], run.run_dir / "evd_curve.png", title, evd_uniform)
    write_summary(run.run_dir, summary)
    run.close()
    logger.info("summary: %s", summary)
    return summary


if __name__ == "__main__":
    run_cli(main)
