"""The tabular IRL loop (MaxEnt, causal MaxEnt, Deep MaxEnt, apprenticeship learning) as a :class:`Trainer`.

One iteration is one exact backward pass (soft value iteration) + forward pass (visitation) + reward update for
:class:`~torchrl_irl.tabular.MaxEntIRL`, or one projection step of
:class:`~torchrl_irl.tabular.ProjectionApprenticeship` (stopping once its margin is within ``epsilon``). The
trainer's counters live in a plain ``progress`` dict (``iteration``, ``evd_history``), the checkpoint component
the maxent recipe has always written, so earlier checkpoints resume. The evaluation hook scores the learned reward
against the world's true reward (which the learner never reads) with the expected value difference (EVD).

Also here: the learned reward as the recipes' artefact (:func:`export_table_reward`), and the figures of a run
(:func:`plot_rewards`, :func:`plot_curve`; matplotlib imported only when they are drawn).
"""

from __future__ import annotations

import logging
import time
from pathlib import Path
from typing import Any

import torch
from tensordict import TensorDict
from tqdm import tqdm

from torchrl_irl.rewards.artefact import REWARD_DIR, build_reward_network, export_reward, reward_network_spec
from torchrl_irl.rewards.transform import LearnedReward
from torchrl_irl.tabular import (
    FiniteMDP,
    MaxEntIRL,
    ProjectionApprenticeship,
    binaryworld,
    expected_value_difference,
    gridworld,
    objectworld,
    reward_correlation,
)
from torchrl_irl.trainers.base import Trainer, TrainerHooks, TrainResult

logger = logging.getLogger(__name__)

__all__ = [
    "WORLD_FEATURES",
    "TabularIRLTrainer",
    "evaluate_reward",
    "export_table_reward",
    "learned_policy",
    "make_world",
    "plot_curve",
    "plot_rewards",
]

#: The worlds and the feature sets each takes (``None``: its features are fixed).
WORLD_FEATURES = {
    "objectworld": ("continuous", "discrete"),
    "gridworld": ("onehot", "coordinates"),
    "binaryworld": None,
}


def make_world(
    name: str,
    grid_size: int,
    *,
    features: str,
    seed: int = 0,
    num_objects: int | None = None,
    num_colours: int = 2,
    **mdp_kwargs: Any,
) -> FiniteMDP:
    """The grid world ``name`` (:data:`WORLD_FEATURES`); ``mdp_kwargs``: wind, horizon, discount, dtype."""
    if name not in WORLD_FEATURES:
        raise ValueError(
            f"env: expected one of {tuple(WORLD_FEATURES)} (the world), got {name!r}. Fix: env=objectworld."
        )
    allowed = WORLD_FEATURES[name]
    if allowed is not None and features not in allowed:
        raise ValueError(f"features: {name} supports {allowed}, got {features!r}. Fix: features={allowed[0]}.")
    if name == "objectworld":
        return objectworld(
            grid_size, num_objects=num_objects, num_colours=num_colours, features=features, seed=seed, **mdp_kwargs
        )
    if name == "binaryworld":
        return binaryworld(grid_size, seed=seed, **mdp_kwargs)
    return gridworld(grid_size, features=features, **mdp_kwargs)


def learned_policy(mdp: FiniteMDP, learner: MaxEntIRL | ProjectionApprenticeship) -> tuple[torch.Tensor, dict]:
    """The learned reward table (CPU) and how EVD scores it (greedy policy of the reward, or the A&N mixture)."""
    if isinstance(learner, ProjectionApprenticeship):
        res = learner.result()
        how = {"policy": [p.cpu() for p in res.policies], "mixture_weights": res.mixture_weights.cpu()}
        return res.reward.cpu(), how
    reward = learner.reward().cpu()
    return reward, {"learned_reward": reward}


def evaluate_reward(mdp: FiniteMDP, reward: torch.Tensor, how: dict) -> dict[str, float]:
    """EVD against the true reward and the correlation of the learned reward with it (``mdp``: the CPU copy)."""
    evd = expected_value_difference(mdp, mdp.reward, **how)
    return {"evd": evd, "reward_correlation": reward_correlation(mdp.reward, reward)}


class TabularIRLTrainer(Trainer):
    """Iterate a tabular IRL learner from ``progress["iteration"]`` to ``num_iterations`` (see the module docstring).

    Args:
        learner: a :class:`~torchrl_irl.tabular.MaxEntIRL` or a :class:`~torchrl_irl.tabular.ProjectionApprenticeship`.

    Keyword Args:
        num_iterations: iterations of the whole run.
        demo_stats: MaxEnt: the demos' visitation statistics (``demo_visitation``), on the learner's device.
        start: MaxEnt: the start distribution (the demos', or ``None`` for the MDP's ``p0``).
        progress: the counters dict (``iteration``, ``evd_history``), checkpointed by the caller as ``progress``.
        hooks: ``evaluate() -> {"eval/evd": ..., ...}`` every ``eval_interval`` iterations and at the start (its
            EVD goes into ``evd_history``), logging, checkpoints.
    """

    unit = "iterations"

    def __init__(
        self,
        learner: MaxEntIRL | ProjectionApprenticeship,
        *,
        num_iterations: int,
        demo_stats: Any = None,
        start: torch.Tensor | None = None,
        progress: dict[str, Any] | None = None,
        hooks: TrainerHooks | None = None,
    ) -> None:
        super().__init__(hooks=hooks)
        if isinstance(learner, MaxEntIRL) and demo_stats is None:
            raise ValueError("demo_stats: MaxEntIRL needs the demos' visitation statistics (demo_visitation).")
        self.learner, self.num_iterations, self.demo_stats, self.start = learner, num_iterations, demo_stats, start
        self.progress = progress if progress is not None else {"iteration": 0, "evd_history": []}
        self.iter_time = 0.0  # seconds in the iterations themselves (no evaluation, logging or checkpoint)

    def state_dict(self) -> dict[str, Any]:
        return {"iteration": self.progress["iteration"], "evd_history": [list(r) for r in self.progress["evd_history"]]}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        self.progress.update(state)

    def evaluate(self, metrics: dict[str, float] | None = None) -> dict[str, float]:
        res = super().evaluate(metrics)
        if "eval/evd" in res:
            self.progress["evd_history"].append([int(self.state.step), res["eval/evd"]])
        return res

    def train(self) -> TrainResult:
        prog, st, learner = self.progress, self.state, self.learner
        st.step = int(prog["iteration"])
        resumed_from = st.step
        if isinstance(learner, MaxEntIRL):
            learner.iteration = st.step
        pbar = tqdm(
            total=self.num_iterations, initial=min(st.step, self.num_iterations), disable=not self.hooks.progress
        )
        if st.step == 0 and self.hooks.evaluate is not None:  # the starting point of the EVD curve
            first: dict[str, float] = {}
            self.evaluate(first)
            if self.hooks.log is not None:
                self.hooks.log(first, 0)
        while st.step < self.num_iterations:
            t0 = time.perf_counter()
            if isinstance(learner, MaxEntIRL):
                diag = learner.step(self.demo_stats, self.start)
            else:
                if learner.converged:
                    logger.info("apprenticeship converged (margin %.3g <= epsilon)", learner.margins[-1])
                    break
                diag = learner.step()
            self.iter_time += time.perf_counter() - t0
            previous = st.step
            st.step = prog["iteration"] = st.step + 1
            metrics = {f"train/{k}": v for k, v in diag.items()}
            stop = self.end_step(previous, metrics)
            if "eval/evd" in metrics:
                pbar.set_postfix(evd=f"{metrics['eval/evd']:.3f}")
            pbar.update(1)
            if stop:
                break
        pbar.close()
        if st.step < self.num_iterations or st.step == resumed_from:
            self._evaluated_at = st.step  # stopped early, or nothing left to do: no extra point on the curve
        return self.finish(resumed_from=resumed_from, iter_time=self.iter_time)


def export_table_reward(
    run_dir: str | Path, mdp: FiniteMDP, reward: torch.Tensor, iteration: int, *, description: str, env_id: str
) -> None:
    """Export a learned state reward as ``<run dir>/reward`` (``LearnedReward.from_run`` reads it on a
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
        Path(run_dir) / REWARD_DIR,
        LearnedReward(table, form="g"),
        network_spec=spec,
        description=description,
        probe=probe,
        env_id=env_id,
        frames=iteration,
    )


def plot_rewards(mdp: FiniteMDP, true_reward, learned_reward, demo_states, path: Path, title: str) -> None:
    """True vs learned reward heat maps and the demos' state visitation, side by side."""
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
    """EVD per iteration (log scale) against the uniform random policy's."""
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
