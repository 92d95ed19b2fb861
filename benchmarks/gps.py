"""Guided Policy Search: the policy alone vs the iLQR controller, vs BC of the same trajectories, vs RL on the
true reward, with the samples each used.

    python benchmarks/gps.py                                  # every task below, seed 0 (~15-25 min on 2 cores)
    python benchmarks/gps.py --tasks pendulum --seeds 0 1

For each task: GPS (the recipe, dual coupling on), the same recipe with ``coupling=false`` (iLQR on the task
cost alone, then BC of its trajectories: the ablation), and the iLQR controller itself, all scored on the env's
true reward from the same held-out initial states (``env.reset(seed=10000 + 100 · seed + i)``), and summarised as
``fraction = (R − R_random) / (R_iLQR − R_random)`` (returns are negative on Pendulum, so a plain ratio would
mislead). Pendulum also shows iLQR from a zero initial guess (where it fails to swing up) and the shipped SAC
expert on the same states. TRPO on the true reward (``recipes/trpo/train.py``) gives the env samples an RL
method needs to reach the GPS policy's return. Raw summaries go to ``<root>/gps_raw.json`` (with the commit, machine
and command), the table to ``gps.md``, the learning curves to ``gps.png``, under the results root (``--root``, else
``$TORCHRL_IRL_BENCH_ROOT``, else ``benchmarks/results``). Every recipe run is one cell there
(``benchmarks/_common.py``): a rerun of the same command skips the finished cells and resumes a stopped one.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import torch
from _common import (
    ROOT,
    Cells,
    add_output_arguments,
    bench_command,
    cell_id,
    commit,
    commit_line,
    mean_std,
    provenance,
    results_root,
    stamp,
    write_result,
)

# the fitted-LG rows' shared settings (each row below names what it adds)
_PENDULUM_LG_TRACKING = [
    "dynamics=lg",
    "lg_tracking=true",
    "num_iterations=3",
    "first_ilqr_iterations=3",
    "ilqr_iterations=3",
    "lg_samples=10",
    "augment_samples=4",
    "augment_noise=0.05",
]
_IP_LG_TRACKING = [
    "dynamics=lg",
    "lg_tracking=true",
    "horizon=100",
    "initial_guess=zeros",
    "num_conditions=4",
    "num_iterations=8",
    "first_ilqr_iterations=5",
    "ilqr_iterations=5",
    "eval_ilqr_iterations=20",
    "augment_samples=4",
    "augment_noise=0.02",
    "minibatch_size=64",
    "rho_init=0.01",
    "rho_growth=3",
]

TASKS = {  # name -> (env, GPS overrides, TRPO overrides or None)
    "pendulum": (
        "Pendulum-v1",
        [],
        ["total_frames=100000", "num_envs=4", "gamma=0.95", "eval_interval=10000", "eval_episodes=5"],
    ),
    "inverted_pendulum": (  # the env's full 1000-step episodes
        "InvertedPendulum-v5",
        [
            "horizon=1000",
            "num_conditions=4",
            "num_iterations=4",
            "first_ilqr_iterations=10",
            "eval_ilqr_iterations=10",
            "augment_samples=4",
            "augment_noise=0.02",
            "minibatch_size=64",
        ],
        ["total_frames=60000", "num_envs=4", "eval_interval=5000", "eval_episodes=5"],
    ),
    "reacher": (
        "Reacher-v5",
        [
            "num_conditions=16",
            "num_iterations=4",
            "first_ilqr_iterations=30",
            "eval_ilqr_iterations=30",
            "augment_samples=2",
            "augment_noise=0.02",
            "minibatch_size=64",
        ],
        ["total_frames=150000", "num_envs=4", "eval_interval=10000", "eval_episodes=5"],
    ),
    "pendulum_lg": (
        "Pendulum-v1",
        ["dynamics=lg", "num_iterations=3", "first_ilqr_iterations=3", "ilqr_iterations=3", "lg_samples=10"],
        None,
    ),
    # the same budget as pendulum_lg; the fit's rollouts stabilised by a frozen-time LQR of the fit so far
    # (lg_tracking=true; benchmarks/gps_lg.py measures why) and the policy data augmented as on MuJoCo
    "pendulum_lg_tracking": ("Pendulum-v1", _PENDULUM_LG_TRACKING, None),
    # pendulum_lg_tracking with a weak start to the coupling (rho 0.01, tripled every iteration: 0.01, 0.03, 0.09).
    # Measured cause of that row's shortfall: the penalty adds rho I to iLQR's Q_uu, and at rho = 1 (500x Pendulum's
    # control curvature l_uu = 0.002) it shrinks the feedback gains K_t that label the augmented pairs (median
    # |K_t| in the history's feedback_gain_norm), while the fitted-model iLQR barely moves the trajectory
    # (accepted steps ~0.001) to win the real cost back; the policy learns too weak a feedback to hold the pole up
    "pendulum_lg_rho_schedule": ("Pendulum-v1", [*_PENDULUM_LG_TRACKING, "rho_init=0.01", "rho_growth=3"], None),
    # InvertedPendulum from a zero guess on the fitted derivatives, the rollouts stabilised (lg_tracking=true),
    # the coupling weak while iLQR still has to catch the pole: rho 0.01, tripled every iteration
    "inverted_pendulum_lg_tracking": ("InvertedPendulum-v5", _IP_LG_TRACKING, None),
    # inverted_pendulum_lg_tracking with the penalty capped at rho_max=0.1 (that row's rho reaches 0.01 * 3^7 = 22,
    # 10^4 x the surrogate's control curvature l_uu = 0.002, and shrinks the gains as on Pendulum)
    "inverted_pendulum_lg_rho_schedule": ("InvertedPendulum-v5", [*_IP_LG_TRACKING, "rho_max=0.1"], None),
    # the policy without the observation standardiser (the other runs have normalize_observations=true)
    "pendulum_raw_obs": ("Pendulum-v1", ["normalize_observations=false"], None),
    "pendulum_lg_raw_obs": (
        "Pendulum-v1",
        [
            "dynamics=lg",
            "num_iterations=6",
            "first_ilqr_iterations=5",
            "ilqr_iterations=5",
            "lg_samples=20",
            "normalize_observations=false",
        ],
        None,
    ),
    "inverted_pendulum_lg": (  # iLQR from a zero guess on the fitted derivatives: where it does not get there
        "InvertedPendulum-v5",
        [
            "dynamics=lg",
            "horizon=100",
            "initial_guess=zeros",
            "num_conditions=4",
            "num_iterations=6",
            "first_ilqr_iterations=5",
            "ilqr_iterations=5",
            "eval_ilqr_iterations=20",
            "augment_samples=4",
            "augment_noise=0.02",
            "minibatch_size=64",
        ],
        None,
    ),
}


def _run(recipe: str, overrides: list[str], cells: Cells, cell: str) -> dict:
    """The recipe in a subprocess as cell ``cell`` (its run: ``cells.run_dir(cell)``)."""

    def go(_: Path) -> dict:
        quiet = ["progress=false"] if recipe == "gps" else []  # the TRPO recipe has no progress bar to switch off
        script = str(ROOT / "recipes" / recipe / "train.py")
        cmd = [sys.executable, script, *overrides, *quiet, *cells.recipe_args(cell)]
        start, load_start = time.perf_counter(), os.getloadavg()
        subprocess.run(cmd, check=True, cwd=ROOT, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
        path = cells.run_dir(cell) / "summary.json"
        if not path.exists():
            raise SystemExit(f"{cell} stopped before its end (checkpointed): rerun the same command to continue.")
        summary = json.loads(path.read_text())
        summary["benchmark_wall_s"] = time.perf_counter() - start
        summary["load_average"] = {"start": list(load_start), "end": list(os.getloadavg())}  # `uptime`'s 1/5/15 min
        summary["benchmark_command"] = " ".join(["python", f"recipes/{recipe}/train.py", *overrides])
        return summary

    return cells.run(cell, go, key={"recipe": recipe, "overrides": overrides})


def _frames_to_reach(curve: list[list[float]], target: float) -> int | None:
    for frames, ret in curve:
        if ret >= target:
            return int(frames)
    return None


def _pendulum_extras(seed: int) -> dict:
    """iLQR from a zero guess (the swing-up fails) and the shipped SAC expert, on the held-out states."""
    from torchrl_irl.control.tasks import make_task
    from torchrl_irl.data import load_expert, load_metadata
    from torchrl_irl.envs import make_env
    from torchrl_irl.trainers.gps import evaluate_ilqr

    seeds = [10_000 + seed * 100 + i for i in range(10)]
    zeros_returns, res = evaluate_ilqr(make_task("Pendulum-v1", initial_guess="zeros"), seeds)
    expert = load_expert("Pendulum-v1", env=make_env("Pendulum-v1"))
    task = make_task("Pendulum-v1")
    env = task.make_env()

    def act(obs, state, t):
        from tensordict import TensorDict
        from torchrl.envs.utils import ExplorationType, set_exploration_type

        with torch.no_grad(), set_exploration_type(ExplorationType.DETERMINISTIC):
            td = expert(TensorDict({"observation": torch.as_tensor(obs, dtype=torch.float32)[None]}, [1]))
        return td["action"][0].numpy()

    expert_returns = np.array([task.run_episode(env, s, act) for s in seeds])
    meta = load_metadata("Pendulum-v1")
    return {
        "ilqr_zero_guess_returns": zeros_returns.tolist(),
        "ilqr_zero_guess_final_angle": [float(abs(((x + np.pi) % (2 * np.pi)) - np.pi)) for x in res.X[:, -1, 0]],
        "sac_expert_returns": expert_returns.tolist(),
        "sac_expert_training_frames": meta.get("frames"),
    }


def _trpo_on_heldout(env_id: str, seed: int, run_dir: Path) -> list[float]:
    """The TRPO run's final policy (its newest checkpoint), deterministic, on the GPS runs' held-out initial states
    (``env.reset(seed=10000 + 100 · seed + i)``, true reward): the same states as the GPS column, where the TRPO
    recipe's own evaluation draws other ones."""
    from omegaconf import OmegaConf
    from tensordict import TensorDict
    from torchrl.checkpoint import Checkpoint
    from torchrl.envs.utils import ExplorationType, set_exploration_type

    from torchrl_irl.control.tasks import make_task
    from torchrl_irl.envs import make_env
    from torchrl_irl.networks import make_actor
    from torchrl_irl.trainers.rundir import intact_checkpoints

    cfg = OmegaConf.load(run_dir / "config.yaml")
    probe = make_env(env_id)
    obs_dim = probe.observation_spec["observation"].shape[-1]
    actor = make_actor(
        probe.action_spec_unbatched,
        obs_dim,
        hidden_sizes=tuple(cfg.hidden_sizes),
        activation=cfg.activation,
        state_dependent_scale=False,
    )
    probe.close()
    actor.load_state_dict(Checkpoint.read_component(intact_checkpoints(run_dir / "checkpoints")[0], "actor"))
    task = make_task(env_id)
    env = task.make_env()

    def act(obs, state, t):
        with torch.no_grad(), set_exploration_type(ExplorationType.DETERMINISTIC):
            td = actor(TensorDict({"observation": torch.as_tensor(obs, dtype=torch.float32)[None]}, [1]))
        return td["action"][0].numpy()

    returns = [task.run_episode(env, 10_000 + seed * 100 + i, act) for i in range(10)]
    env.close()
    return returns


def _fraction(summary: dict, reference: float) -> float:
    random = summary["random_return_mean"]
    return (summary["final_return_mean"] - random) / (reference - random)


def _ms(xs: list[float], fmt: str = ".1f") -> str:
    return f"{np.mean(xs):{fmt}} ± {np.std(xs):{fmt}}" if len(xs) > 1 else f"{xs[0]:{fmt}}"


def _row(name: str, entries: dict[int, dict]) -> str:
    """One task aggregated over its seeds: mean ± std over seeds (each seed: 10 held-out episodes)."""
    seeds = sorted(entries)
    gps = [entries[s]["gps"] for s in seeds]
    bcs = [entries[s]["bc"] for s in seeds if "bc" in entries[s]]
    fractions = [g["fraction_of_ilqr"] for g in gps]
    per_seed = ", ".join(f"{f:.2f}" for f in fractions)
    reach = []
    for s in seeds:  # every TRPO run of the seed: the task's budget ("trpo") and any --trpo-frames ("trpo_<N>")
        target = entries[s]["gps"]["final_return_mean"]
        runs = sorted((e for k, e in entries[s].items() if k.split("_")[0] == "trpo"), key=lambda e: e["env_steps"])
        for trpo in (t for t in runs if "heldout_returns" not in t):  # own evaluation states only (kept as measured)
            frames = _frames_to_reach(trpo["eval_curve"], target)
            best = max((r for _, r in trpo["eval_curve"]), default=float("nan"))
            reach.append(
                f"seed {s}: {frames} (of {trpo['env_steps']})"
                if frames is not None
                else f"seed {s}: not within {trpo['env_steps']} (best {best:.1f})"
            )
        ladder = [(t["env_steps"], float(np.mean(t["heldout_returns"]))) for t in runs if "heldout_returns" in t]
        if ladder:  # budget runs, each final policy on the GPS column's held-out states
            first = next((i for i, (_, r) in enumerate(ladder) if r >= target), None)
            if first is None:
                steps, best = max(ladder, key=lambda x: x[1])
                reach.append(f"seed {s}: not within {ladder[-1][0]} on the GPS states (best {best:.1f} at {steps})")
            else:
                below = f"; {ladder[first - 1][0]}: {ladder[first - 1][1]:.1f}" if first else ""
                reach.append(f"seed {s}: {ladder[first][0]} on the GPS states ({ladder[first][1]:.1f}{below})")
    if gps[0]["dynamics"] == "lg":
        samples = _ms([float(g["env_steps"]) for g in gps], ".0f")
    else:
        samples = f"0 (model; {_ms([float(g['model_steps']) for g in gps], '.0f')} model steps)"
    bc = (
        f"{_ms([b['final_return_mean'] for b in bcs])} ({_ms([b['fraction_of_ilqr'] for b in bcs], '.2f')}; "
        f"seeds {', '.join(str(s) for s in seeds if 'bc' in entries[s])})"
        if bcs
        else "—"
    )
    threshold = "yes" if all(f >= 0.9 for f in fractions) else "no"
    return (
        f"| {name} | {gps[0]['dynamics']} | {', '.join(map(str, seeds))} | "
        f"{_ms([g['final_return_mean'] for g in gps])} | {_ms([g['ilqr_return_mean'] for g in gps])} | "
        f"{_ms([g['random_return_mean'] for g in gps])} | **{_ms(fractions, '.2f')}** ({per_seed}) | {threshold} | "
        f"{bc} | {samples} | {'; '.join(reach) if reach else '—'} |"
    )


def _by_task(raw: dict) -> dict[str, dict[int, dict]]:
    tasks: dict[str, dict[int, dict]] = {}
    for key, entry in raw["runs"].items():
        name, seed = key.split("/seed")
        tasks.setdefault(name, {})[int(seed)] = entry
    return tasks


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--tasks", nargs="+", default=list(TASKS), choices=list(TASKS))
    parser.add_argument("--seeds", nargs="+", type=int, default=[0])
    parser.add_argument("--no-trpo", action="store_true", help="skip the TRPO runs")
    parser.add_argument("--no-bc", action="store_true", help="skip the BC ablation (coupling=false) runs")
    parser.add_argument("--trpo-only", action="store_true", help="only the TRPO baselines (with --append)")
    parser.add_argument(
        "--trpo-frames",
        type=int,
        nargs="+",
        default=None,
        help="TRPO budgets in env steps (one run each) instead of the task's; kept beside the task-budget run "
        "(as trpo_<N>)",
    )
    parser.add_argument("--append", action="store_true", help="add these runs to the existing gps_raw.json")
    add_output_arguments(parser, render_help="re-render gps.md/gps.png from gps_raw.json")
    args = parser.parse_args()
    root = results_root(args.root)
    cells = Cells("gps", root)
    if args.render_only:
        render(json.loads((root / "gps_raw.json").read_text()), root)
        return
    raw = {**provenance(bench_command("gps.py"), with_stamp=False), "runs": {}}
    raw_path = root / "gps_raw.json"
    if args.append and raw_path.exists():
        previous = json.loads(raw_path.read_text())
        raw["runs"] = previous["runs"]
        raw["command"] = previous["command"] + " && " + raw["command"]
        commits = [*previous["commit"].split(", "), raw["commit"]]
        raw["commit"] = ", ".join(dict.fromkeys(commits))  # every commit that produced a run, once
    path = root / "gps_raw.json"

    def save() -> None:  # after every run, so that an interrupted benchmark keeps what it measured
        write_result("gps_raw.json", json.dumps(raw, indent=2) + "\n", root)

    # GPS and its BC ablation on every task first, then the (slower) TRPO baselines
    for name in [] if args.trpo_only else args.tasks:
        env, overrides, _ = TASKS[name]
        for seed in args.seeds:
            key = f"{name}/seed{seed}"
            base = [f"env={env}", f"seed={seed}", *overrides]
            entry = raw["runs"].setdefault(key, {})
            entry["gps"] = _run("gps", base, cells, cell_id(name, f"seed{seed}", "gps"))
            if not args.no_bc:
                entry["bc"] = _run("gps", [*base, "coupling=false"], cells, cell_id(name, f"seed{seed}", "bc"))
            if name == "pendulum":
                entry["extras"] = _pendulum_extras(seed)
            save()
            print(
                f"{key}: GPS {entry['gps']['final_return_mean']:.1f} (fraction {entry['gps']['fraction_of_ilqr']:.2f})",
                flush=True,
            )
    for name in [] if args.no_trpo else args.tasks:
        env, _, trpo_overrides = TASKS[name]
        for seed in args.seeds if trpo_overrides is not None else []:
            key = f"{name}/seed{seed}"
            for frames in args.trpo_frames or [None]:  # None: the task's budget, stored as "trpo"
                overrides = [f"env={env}", f"seed={seed}", *trpo_overrides]
                which = "trpo"
                if frames is not None:
                    overrides = [f"total_frames={frames}" if o.startswith("total_frames=") else o for o in overrides]
                    which = f"trpo_{frames}"
                cell = cell_id(name, f"seed{seed}", which)
                raw["runs"][key][which] = _run("trpo", overrides, cells, cell)
                raw["runs"][key][which]["heldout_returns"] = _trpo_on_heldout(env, seed, cells.run_dir(cell))
                save()
            print(f"{key}: TRPO done", flush=True)
    render(raw, root)
    print(f"wrote {path}")


def render(raw: dict, root: Path) -> None:
    lines = [
        "### Guided Policy Search: the policy alone vs iLQR, BC of the same trajectories, and TRPO",
        "",
        f"{stamp() if raw['commit'] == commit() else commit_line(raw)}. "
        f"Command: `{raw['command']}`. Returns on the env's true reward, 10 held-out initial states per seed, "
        "mean ± std over seeds; fraction = (R − R_random) / (R_iLQR − R_random). TRPO column, per seed: 'on the GPS states' -- "
        "the smallest of the TRPO budgets run (`--trpo-frames`, seeded, one run each) whose final deterministic "
        "policy reaches the GPS policy's return on the same 10 held-out states (its return; the next smaller "
        "budget's); otherwise the env steps at which a run's own evaluation (its recipe's 5 evaluation states, "
        "not the GPS ones; the first runs) first reached it.",
        "",
        "| task | dynamics | seeds | GPS policy alone | iLQR controller | random | fraction of iLQR (per seed) | "
        "≥ 0.9 on every seed | BC of iLQR trajectories (fraction) | env samples used by GPS | "
        "TRPO env samples to reach the GPS policy's return |",
        "|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for name, entries in _by_task(raw).items():
        lines.append(_row(name, entries))
    for name, entries in _by_task(raw).items():
        seeds = [s for s in sorted(entries) if entries[s].get("extras")]
        if not seeds:
            continue
        ex = {s: entries[s]["extras"] for s in seeds}
        zeros = [r for s in seeds for r in ex[s]["ilqr_zero_guess_returns"]]
        angles = [a for s in seeds for a in ex[s]["ilqr_zero_guess_final_angle"]]
        expert = [r for s in seeds for r in ex[s]["sac_expert_returns"]]

        def of_expert(which: str, entries=entries, ex=ex, seeds=seeds) -> str:
            return ", ".join(
                f"{_fraction(entries[s][which], float(np.mean(ex[s]['sac_expert_returns']))):.2f}"
                for s in seeds
                if which in entries[s]
            )

        bc_seeds = [s for s in seeds if "bc" in entries[s]]
        lines += [
            "",
            f"{name} (seeds {', '.join(map(str, seeds))}, all held-out episodes together): iLQR from a zero initial "
            f"guess returns {mean_std(zeros)} — it stalls in a local minimum that does not swing up (final |θ| "
            f"{mean_std(angles)} rad from upright); the runs above start iLQR from an energy-pumping rollout "
            f"(`initial_guess=auto`). The shipped SAC expert returns {mean_std(expert)} on the same states (trained "
            f"on {ex[seeds[0]]['sac_expert_training_frames']} env steps): the GPS policy reaches "
            f"{of_expert('gps')} of it (per seed)"
            + (
                f", BC of the iLQR trajectories {of_expert('bc')} (seeds {', '.join(map(str, bc_seeds))})"
                if bc_seeds
                else ""
            )
            + " (same normalisation, SAC in place of iLQR).",
        ]
    lines += ["", "![GPS learning curves](gps.png)", ""]
    write_result("gps.md", "\n".join(lines), root)
    _plot(raw, root)


def _plot(raw: dict, root: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    tasks = _by_task(raw)
    fig, axes = plt.subplots(1, len(tasks), figsize=(4 * len(tasks), 3.2), squeeze=False)
    for ax, (name, entries) in zip(axes[0], tasks.items(), strict=True):
        for label, which in (("GPS", "gps"), ("BC of iLQR", "bc")):
            curves = [
                [h["eval_return"] for h in e[which]["history"] if "eval_return" in h]
                for e in entries.values()
                if which in e
            ]
            curves = [c for c in curves if c]
            if curves:
                n = min(len(c) for c in curves)
                arr = np.array([c[:n] for c in curves])
                it = np.arange(1, n + 1)
                ax.plot(it, arr.mean(0), marker="o", label=f"{label} ({len(curves)} seeds)")
                ax.fill_between(it, arr.min(0), arr.max(0), alpha=0.2)
        gps = [e["gps"] for e in entries.values()]
        ax.axhline(np.mean([g["ilqr_return_mean"] for g in gps]), color="k", ls="--", lw=1, label="iLQR")
        ax.axhline(np.mean([g["random_return_mean"] for g in gps]), color="gray", ls=":", lw=1, label="random")
        ax.set_title(name, fontsize=9)
        ax.set_xlabel("GPS iteration")
        ax.set_ylabel("held-out return")
    axes[0][0].legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(root / "gps.png", dpi=100)


if __name__ == "__main__":
    main()
