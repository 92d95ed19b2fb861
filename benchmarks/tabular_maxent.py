"""Tabular MaxEnt IRL benchmark: (a) seconds per gradient iteration vs grid size, against a dense numpy
reference; (b) expected value difference vs number of demonstrations, linear vs Deep MaxEnt.

    python benchmarks/tabular_maxent.py                 # both parts, ~5 min on 2 cores
    python benchmarks/tabular_maxent.py --part timing   # or --part evd
    python benchmarks/tabular_maxent.py --quick         # smaller, for a smoke run

(a) One MaxEnt IRL gradient iteration = the backward pass (soft value iteration, horizon 100) + the forward
pass (state-visitation DP) on N x N objectworlds (5 actions, wind 0.3), as in
:func:`torchrl_irl.tabular.maxent_gradient`. The reference is a dense numpy implementation of the same passes
written the way imitation's MCE IRL does them (``mce_partition_fh`` / ``mce_occupancy_measures``: a dense
``(S, A, S)`` transition tensor, ``T @ V`` per step, a loop over actions in the forward pass); it is written
here from the formulas, not copied. Both run on one thread; we report wall time (the machine is shared) and
the process CPU time, which is what the code itself costs.

(b) EVD of the greedy policy for the learned reward, on 32 x 32 objectworlds (horizon 50, 64 objects), for
linear MaxEnt (Ziebart et al. 2008) and Deep MaxEnt (Wulfmeier et al. 2016), over several seeds.

(c) Apprenticeship learning (Abbeel & Ng 2004) on the same worlds and demos, projection vs max-margin (the QP
solved exactly): EVD of the final policy mixture, and the margin ``||mu_E - mu_bar||`` it ends at
(``python benchmarks/tabular_maxent.py --part apprenticeship``, ``tabular_maxent_apprenticeship.md``).

Writes ``benchmarks/results/tabular_maxent_timing.md``, ``tabular_maxent_evd.md``, ``tabular_maxent_timing.png``
and ``tabular_maxent_evd_vs_demos.png``.
"""

from __future__ import annotations

import argparse
import json
import os
import sys

ARGS = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
ARGS.add_argument("--part", choices=("timing", "evd", "apprenticeship", "all"), default="all")
ARGS.add_argument("--apprenticeship-iterations", type=int, default=30, help="iterations per run in part (c)")
ARGS.add_argument("--quick", action="store_true", help="small sizes and budgets (smoke run)")
ARGS.add_argument("--threads", type=int, default=1, help="torch and BLAS threads (default 1)")
ARGS.add_argument("--seeds", type=int, default=2, help="seeds per point in part (b)")
ARGS.add_argument("--iterations", type=int, default=150, help="MaxEnt iterations per run in part (b)")

if __name__ == "__main__":
    _args = ARGS.parse_args()
    # numpy's OpenBLAS reads this when first loaded: both implementations get the same number of threads
    os.environ["OPENBLAS_NUM_THREADS"] = str(_args.threads)
    os.environ["OMP_NUM_THREADS"] = str(_args.threads)

import statistics  # noqa: E402
import time  # noqa: E402
import warnings  # noqa: E402
from datetime import datetime, timezone  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402
import torch  # noqa: E402

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _common import RESULTS, commit, machine  # noqa: E402

from torchrl_irl.tabular import (  # noqa: E402
    DeepReward,
    MaxEntIRL,
    MaxMarginApprenticeship,
    ProjectionApprenticeship,
    expected_value_difference,
    maxent_gradient,
    objectworld,
    reward_correlation,
    sample_trajectories,
    uniform_policy,
    value_iteration,
)

HORIZON = 100
warnings.filterwarnings("ignore", message="Sparse CSR tensor support is in beta")


# ----------------------------------------------------------------------------- dense numpy reference
def _np_logsumexp(x: np.ndarray, axis: int) -> np.ndarray:
    m = x.max(axis=axis, keepdims=True)
    return (m + np.log(np.exp(x - m).sum(axis=axis, keepdims=True))).squeeze(axis)


def numpy_dense_iteration(transitions: np.ndarray, reward: np.ndarray, p0: np.ndarray, horizon: int) -> np.ndarray:
    """Causal soft value iteration + visitation with a dense ``(S, A, S)`` tensor (imitation's MCE IRL style).

    Backward: ``Q_t = r + T @ V_{t+1}``, ``V_t = logsumexp_a Q_t``; ``pi = exp(Q - V)``. Forward:
    ``D_t = sum_a (D_{t-1} * pi_{t-1}[:, a]) @ T[:, a, :]``. Returns the state visitation ``sum_t D_t``.
    """
    n_states, n_actions, _ = transitions.shape
    q = np.empty((horizon, n_states, n_actions))
    v = np.empty((horizon, n_states))
    q[horizon - 1] = reward[:, None]
    v[horizon - 1] = _np_logsumexp(q[horizon - 1], axis=1)
    for t in range(horizon - 2, -1, -1):
        q[t] = reward[:, None] + transitions @ v[t + 1]
        v[t] = _np_logsumexp(q[t], axis=1)
    pi = np.exp(q - v[:, :, None])
    d = np.zeros((horizon, n_states))
    d[0] = p0
    for t in range(1, horizon):
        for a in range(n_actions):
            d[t] += (d[t - 1] * pi[t - 1, :, a]) @ transitions[:, a, :]
    return d.sum(0)


def csr_iteration(p_csr: torch.Tensor, pt_csr: torch.Tensor, reward: torch.Tensor, p0: torch.Tensor, horizon: int):
    """The same causal passes with ``torch.sparse`` CSR products (the design alternative to successor slots):
    ``Q_t = r + P @ V_{t+1}`` with ``P`` the ``(S*A, S)`` CSR matrix, ``mu_{t+1} = P^T @ (mu_t * pi_t)``."""
    n_states = p0.numel()
    n_actions = p_csr.shape[0] // n_states
    log_pi = torch.empty(horizon, n_states, n_actions, dtype=reward.dtype)
    v = torch.zeros(n_states, dtype=reward.dtype)
    for t in range(horizon - 1, -1, -1):
        q = reward.unsqueeze(-1) + (p_csr @ v.unsqueeze(-1)).view(n_states, n_actions)
        v = torch.logsumexp(q, -1)
        log_pi[t] = q - v.unsqueeze(-1)
    mu, total = p0, torch.zeros_like(p0)
    for t in range(horizon):
        total += mu
        d = mu.unsqueeze(-1) * log_pi[t].exp()
        mu = (pt_csr @ d.reshape(-1, 1)).squeeze(-1)
    return total


# ----------------------------------------------------------------------------- (a) timing
def _time(fn, repeats: int, warmup: int = 1) -> tuple[float, float]:
    for _ in range(warmup):
        fn()
    walls, cpus = [], []
    for _ in range(repeats):
        w0, c0 = time.perf_counter(), time.process_time()
        fn()
        walls.append(time.perf_counter() - w0)
        cpus.append(time.process_time() - c0)
    return statistics.median(walls), statistics.median(cpus)


def timing(quick: bool) -> tuple[list[dict], list[str]]:
    sizes = (16, 32) if quick else (32, 64, 128, 256)
    repeats = {16: 3, 32: 5, 64: 5, 128: 3, 256: 2}
    numpy_sizes = {16: 2, 32: 3} if quick else {32: 3, 64: 1}
    csr_sizes = {32: 2} if quick else {64: 2, 128: 2}
    rows, notes = [], []
    for n in sizes:
        mdp = objectworld(n, horizon=HORIZON, seed=0)
        s, a = mdp.num_states, mdp.num_actions
        theta = 0.1 * torch.randn(mdp.feature_dim, generator=torch.Generator().manual_seed(0), dtype=torch.float64)
        reward = mdp.features @ theta
        demo = torch.full((s,), HORIZON / s, dtype=torch.float64)
        row = {"grid": n, "states": s, "sat": s * a * HORIZON}
        for variant, dtype in (("causal", torch.float64), ("causal", torch.float32), ("maxent", torch.float64)):
            m = mdp if dtype == torch.float64 else mdp.to(dtype)
            r, d = reward.to(dtype), demo.to(dtype)
            ws: dict = {}
            wall, cpu = _time(
                lambda m=m, r=r, d=d, ws=ws, v=variant: maxent_gradient(m, r, d, variant=v, workspace=ws), repeats[n]
            )
            key = f"{variant}_{'f64' if dtype == torch.float64 else 'f32'}"
            row[key] = wall
            row[key + "_cpu"] = cpu
            print(f"  {n}x{n} {key}: {wall:.4f} s wall, {cpu:.4f} s CPU", flush=True)
        if n in csr_sizes:
            p_coo = mdp.sparse_transitions()
            p_csr, pt_csr = p_coo.to_sparse_csr(), p_coo.t().coalesce().to_sparse_csr()
            p0 = mdp.initial_distribution
            wall, cpu = _time(
                lambda a=p_csr, b=pt_csr, r=reward, q=p0: csr_iteration(a, b, r, q, HORIZON), csr_sizes[n]
            )
            row["csr"], row["csr_cpu"] = wall, cpu
            print(f"  {n}x{n} torch.sparse CSR: {wall:.3f} s wall, {cpu:.3f} s CPU", flush=True)
        if n in numpy_sizes:
            dense = mdp.dense_transitions().numpy()
            r_np, p0 = reward.numpy(), mdp.initial_distribution.numpy()
            wall, cpu = _time(
                lambda d=dense, r=r_np, q=p0: numpy_dense_iteration(d, r, q, HORIZON), numpy_sizes[n], warmup=0
            )
            row["numpy"], row["numpy_cpu"] = wall, cpu
            ours = maxent_gradient(mdp, reward, demo, variant="causal").expected_visitation.sum(-1).numpy()
            err = float(np.abs(numpy_dense_iteration(dense, r_np, p0, HORIZON) - ours).max()) if n <= 32 else None
            if err is not None:
                notes.append(f"{n}x{n}: max |visitation_numpy - visitation_torch| = {err:.1e} (same passes).")
            print(f"  {n}x{n} numpy dense: {wall:.3f} s wall, {cpu:.3f} s CPU", flush=True)
            del dense
        rows.append(row)
    return rows, notes


def timing_table(rows: list[dict]) -> str:
    out = [
        "| grid | states S | S·A·T | causal f64 (s) | causal f32 (s) | Ziebart 2008 f64 (s) | ns per S·A·T (causal f64, CPU) "
        "| torch.sparse CSR, causal f64 (s) | dense numpy (s) | speed-up vs numpy (wall / CPU) |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        numpy_cell, speed = "n/a", "n/a"
        csr_cell = f"{r['csr']:.3f} ({r['csr_cpu']:.3f} CPU)" if "csr" in r else "–"
        if "numpy" in r:
            numpy_cell = f"{r['numpy']:.2f} ({r['numpy_cpu']:.2f} CPU)"
            speed = f"**{r['numpy'] / r['causal_f64']:.0f}×** / {r['numpy_cpu'] / r['causal_f64_cpu']:.0f}×"
        elif r["states"] >= 128 * 128:
            gb = r["states"] ** 2 * 5 * 8 / 1e9
            numpy_cell = f"n/a (dense T: {gb:.0f} GB)"
        out.append(
            f"| {r['grid']}×{r['grid']} | {r['states']:,} | {r['sat'] / 1e6:.1f} M | {r['causal_f64']:.3f} "
            f"({r['causal_f64_cpu']:.3f} CPU) | {r['causal_f32']:.3f} ({r['causal_f32_cpu']:.3f} CPU) | "
            f"{r['maxent_f64']:.3f} ({r['maxent_f64_cpu']:.3f} CPU) | {1e9 * r['causal_f64_cpu'] / r['sat']:.0f} | "
            f"{csr_cell} | {numpy_cell} | {speed} |"
        )
    return "\n".join(out)


def plot_timing(rows: list[dict], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    x = [r["sat"] for r in rows]
    fig, ax = plt.subplots(figsize=(6.4, 4.2), constrained_layout=True)
    for key, label in (
        ("causal_f64", "torch, causal, float64"),
        ("causal_f32", "torch, causal, float32"),
        ("maxent_f64", "torch, Ziebart 2008, float64"),
    ):
        ax.loglog(x, [r[key + "_cpu"] for r in rows], marker="o", label=label + " (CPU s)")
    np_rows = [r for r in rows if "numpy" in r]
    if np_rows:
        ax.loglog(
            [r["sat"] for r in np_rows],
            [r["numpy_cpu"] for r in np_rows],
            marker="s",
            color="k",
            label="dense numpy reference (CPU s)",
        )
    ref = rows[-1]  # anchor at the largest grid, where per-op overheads no longer dominate
    ax.loglog(x, [ref["causal_f64_cpu"] * xi / ref["sat"] for xi in x], ls=":", color="grey", label="linear in S·A·T")
    for r in rows:
        ax.annotate(f"{r['grid']}²", (r["sat"], r["causal_f64_cpu"]), textcoords="offset points", xytext=(4, -12))
    ax.axhline(0.2, color="tab:red", lw=0.8, ls="--", label="0.2 s target (128²)")
    ax.set_xlabel("states × actions × horizon")
    ax.set_ylabel("seconds per gradient iteration")
    ax.set_title("MaxEnt IRL backward + forward pass, objectworld, T=100")
    ax.legend(fontsize=7)
    fig.savefig(path, dpi=120)
    plt.close(fig)


# ----------------------------------------------------------------------------- (b) EVD vs demos
def evd_vs_demos(quick: bool, seeds: int, iterations: int) -> tuple[dict, float]:
    size, horizon = (12, 24) if quick else (32, 50)
    demo_counts = (2, 8, 32) if quick else (1, 2, 4, 8, 16, 32, 64, 128)
    setups = {
        "linear MaxEnt, continuous features": ("linear", "continuous"),
        "Deep MaxEnt, continuous features": ("deep", "continuous"),
        "linear MaxEnt, discrete features": ("linear", "discrete"),
    }
    results: dict[str, dict[int, list[float]]] = {name: {n: [] for n in demo_counts} for name in setups}
    uniform = []
    for seed in range(seeds):
        worlds = {f: objectworld(size, horizon=horizon, features=f, seed=seed) for f in ("continuous", "discrete")}
        expert = value_iteration(worlds["continuous"], worlds["continuous"].reward).policy
        uniform.append(
            expected_value_difference(
                worlds["continuous"], worlds["continuous"].reward, policy=uniform_policy(worlds["continuous"])
            )
        )
        pool = sample_trajectories(
            worlds["continuous"], expert, max(demo_counts), generator=torch.Generator().manual_seed(1000 + seed)
        )
        for n in demo_counts:
            demos = pool.select(n)  # nested subsets: more demos always include the fewer
            for name, (algo, feats) in setups.items():
                mdp = worlds[feats]
                torch.manual_seed(seed)
                if algo == "deep":
                    learner = MaxEntIRL(
                        mdp,
                        DeepReward.for_mdp(mdp, (32, 32)),
                        variant="causal",
                        lr=0.01,
                        weight_decay=1e-4,
                        reward_l2=1e-2,
                    )
                else:
                    learner = MaxEntIRL(mdp, variant="maxent", lr=0.05)
                reward = learner.fit(demos, iterations).reward
                evd = expected_value_difference(mdp, mdp.reward, reward)
                results[name][n].append(evd)
                print(
                    f"  seed {seed} demos {n:4d} {name}: EVD {evd:.2f} "
                    f"(corr {reward_correlation(mdp.reward, reward):.2f})",
                    flush=True,
                )
    return results, statistics.mean(uniform)


def evd_apprenticeship(quick: bool, seeds: int, iterations: int) -> tuple[dict, dict, float]:
    """Part (c): EVD of the final mixture and the last margin, projection vs max-margin, per demo count."""
    size, horizon = (12, 24) if quick else (32, 50)
    demo_counts = (2, 8, 32) if quick else (1, 4, 16, 64)
    methods = {"projection": ProjectionApprenticeship, "max-margin (exact QP)": MaxMarginApprenticeship}
    names = [f"{m}, {f} features" for f in ("discrete", "continuous") for m in methods]
    evd: dict[str, dict[int, list[float]]] = {name: {n: [] for n in demo_counts} for name in names}
    margin: dict[str, dict[int, list[float]]] = {name: {n: [] for n in demo_counts} for name in names}
    uniform = []
    for seed in range(seeds):
        worlds = {f: objectworld(size, horizon=horizon, features=f, seed=seed) for f in ("continuous", "discrete")}
        truth = worlds["continuous"].reward
        expert = value_iteration(worlds["continuous"], truth).policy
        uniform.append(
            expected_value_difference(worlds["continuous"], truth, policy=uniform_policy(worlds["continuous"]))
        )
        pool = sample_trajectories(
            worlds["continuous"], expert, max(demo_counts), generator=torch.Generator().manual_seed(1000 + seed)
        )
        for n in demo_counts:
            demos = pool.select(n)
            for feats in ("discrete", "continuous"):
                mdp = worlds[feats]
                mu_e = demos.feature_expectations(mdp)
                for method, cls in methods.items():
                    res = cls(mdp, mu_e, epsilon=1e-6).fit(iterations)
                    name = f"{method}, {feats} features"
                    value = expected_value_difference(
                        mdp, truth, policy=res.policies, mixture_weights=res.mixture_weights
                    )
                    evd[name][n].append(value)
                    margin[name][n].append(float((mu_e - res.mixture_feature_expectations).norm()))
                    print(f"  seed {seed} demos {n:4d} {name}: EVD {value:.2f} margin {margin[name][n][-1]:.4f}")
    return evd, margin, statistics.mean(uniform)


def evd_table(results: dict, uniform: float) -> str:
    counts = list(next(iter(results.values())))
    out = ["| method | " + " | ".join(f"{n} demos" for n in counts) + " |", "|---|" + "---|" * len(counts)]
    for name, per_n in results.items():
        cells = []
        for n in counts:
            v = per_n[n]
            sd = statistics.pstdev(v) if len(v) > 1 else 0.0
            cells.append(f"{statistics.mean(v):.2f} ± {sd:.2f}")
        out.append(f"| {name} | " + " | ".join(cells) + " |")
    out.append(f"| uniform random policy | {uniform:.2f} |" + " |" * (len(counts) - 1))
    return "\n".join(out)


def plot_evd(results: dict, uniform: float, path: Path, title: str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6.4, 4.2), constrained_layout=True)
    styles = {"linear": ("tab:blue",), "Deep": ("tab:red",)}
    for name, per_n in results.items():
        counts = list(per_n)
        mean = np.array([statistics.mean(per_n[n]) for n in counts])
        sd = np.array([statistics.pstdev(per_n[n]) if len(per_n[n]) > 1 else 0.0 for n in counts])
        colour = styles["Deep" if name.startswith("Deep") else "linear"][0]
        ls = "-" if "continuous" in name else "--"
        ax.plot(counts, mean, marker="o", color=colour, ls=ls, label=name)
        ax.fill_between(counts, np.maximum(mean - sd, 1e-3), mean + sd, color=colour, alpha=0.12)
    ax.set_xscale("log", base=2)
    ax.set_yscale("log")
    counts = list(next(iter(results.values())))
    ax.set_xticks(counts, [str(c) for c in counts])
    ax.minorticks_off()
    ticks = [t for t in (1, 2, 3, 5, 10, 20, 30, 50) if t <= 1.2 * uniform]
    ax.set_yticks(ticks, [str(t) for t in ticks])
    ax.axhline(uniform, color="grey", ls=":", label=f"uniform random policy ({uniform:.0f})")
    ax.set_xlabel("number of demonstrations")
    ax.set_ylabel("expected value difference (lower is better)")
    ax.set_title(title, fontsize=10)
    ax.legend(fontsize=7)
    fig.savefig(path, dpi=120)
    plt.close(fig)


# ----------------------------------------------------------------------------- main
def header(command: str) -> str:
    load = os.getloadavg()
    when = datetime.now(timezone.utc).strftime("%Y-%m-%d %H:%M UTC")
    return (
        f"commit `{commit()}`, machine: {machine()}; {torch.get_num_threads()} torch thread(s), numpy/OpenBLAS "
        f"{os.environ.get('OPENBLAS_NUM_THREADS', '?')}; load average at the end {load[0]:.1f} / {load[1]:.1f} "
        f"(1 / 5 min) -- the 2 cores were shared with other jobs, so wall times are noisy and CPU times (process "
        f"time of this benchmark) are the steadier measure. {when}.\nCommand: `{command}`"
    )


def write_raw(name: str, command: str, data: dict) -> None:
    """The numbers behind a table, with the commit, machine, load and command they came from."""
    raw = {
        "commit": commit(),
        "machine": machine(),
        "date": datetime.now(timezone.utc).strftime("%Y-%m-%d %H:%M UTC"),
        "load_average": list(os.getloadavg()),
        "command": command,
        **data,
    }
    (RESULTS / name).write_text(json.dumps(raw, indent=1, default=float) + "\n")


def main(args: argparse.Namespace) -> None:
    torch.set_num_threads(args.threads)
    RESULTS.mkdir(parents=True, exist_ok=True)
    command = "python benchmarks/tabular_maxent.py" + (" " + " ".join(sys.argv[1:]) if sys.argv[1:] else "")
    if args.part in ("timing", "all"):
        print("(a) seconds per MaxEnt gradient iteration (backward + forward pass), objectworld, T=100", flush=True)
        rows, notes = timing(args.quick)
        table = timing_table(rows)
        print(table)
        plot_timing(rows, RESULTS / "tabular_maxent_timing.png")
        text = [
            "### Tabular MaxEnt IRL: seconds per gradient iteration (backward + forward pass)",
            "",
            f"N×N objectworld, 5 actions, wind 0.3, horizon T = {HORIZON}, 4 continuous features; median over "
            "repeats after one warm-up. Wall seconds, with the process CPU seconds in brackets. *causal*: "
            "maximum causal entropy (soft value iteration + visitation); *Ziebart 2008*: the original MaxEnt "
            "backward pass (log-sum over successors) and its exact tilted forward pass. The dense numpy "
            "reference runs the same causal passes with a dense (S, A, S) tensor, as imitation's MCE IRL does.",
            "",
            table,
            "",
            *notes,
            "",
            header(command),
        ]
        (RESULTS / "tabular_maxent_timing.md").write_text("\n".join(text) + "\n")
        write_raw("tabular_maxent_timing_raw.json", command, {"rows": rows, "notes": notes})
    if args.part in ("apprenticeship", "all"):
        print("(c) apprenticeship learning: projection vs max-margin", flush=True)
        evd, margin, uniform = evd_apprenticeship(args.quick, args.seeds, args.apprenticeship_iterations)
        size, horizon = (12, 24) if args.quick else (32, 50)
        title = f"objectworld {size}×{size}, T={horizon}, wind 0.3: mean ± sd over {args.seeds} seeds"
        text = [
            "### Apprenticeship learning: projection vs max-margin, EVD of the policy mixture",
            "",
            f"{title}; the same worlds and demo pools as the MaxEnt table; {args.apprenticeship_iterations} "
            "iterations (or until the margin reaches 1e-6). EVD of the final mixture (pick π_j with probability "
            "λ_j at the start of an episode) under the true reward; below it, ‖μ_E − μ̄‖ of that mixture. The "
            "objectworld reward is not linear in either feature set, so a margin near 0 need not mean EVD 0.",
            "",
            evd_table(evd, uniform),
            "",
            "‖μ_E − μ̄‖ of the final mixture:",
            "",
            evd_table(margin, 0.0).rsplit("\n", 1)[0],
            "",
            header(f"python benchmarks/tabular_maxent.py --part apprenticeship --seeds {args.seeds}"),
        ]
        (RESULTS / "tabular_maxent_apprenticeship.md").write_text("\n".join(text) + "\n")
        write_raw(
            "tabular_maxent_apprenticeship_raw.json",
            command,
            {
                "evd": {k: {str(n): v for n, v in per.items()} for k, per in evd.items()},
                "margin": {k: {str(n): v for n, v in per.items()} for k, per in margin.items()},
                "uniform": uniform,
                "iterations": args.apprenticeship_iterations,
            },
        )
    if args.part in ("evd", "all"):
        print("(b) EVD vs number of demonstrations", flush=True)
        results, uniform = evd_vs_demos(args.quick, args.seeds, args.iterations)
        size, horizon = (12, 24) if args.quick else (32, 50)
        table = evd_table(results, uniform)
        print(table)
        title = f"objectworld {size}×{size}, T={horizon}, wind 0.3: mean ± sd over {args.seeds} seeds"
        plot_evd(results, uniform, RESULTS / "tabular_maxent_evd_vs_demos.png", title)
        text = [
            "### Tabular MaxEnt IRL: expected value difference vs number of demonstrations",
            "",
            f"{title}; {size * size // 16} objects, 2 colours; demos from the optimal policy (value iteration), "
            f"nested subsets of one pool per seed; {args.iterations} Adam iterations per run. Linear MaxEnt: "
            "Ziebart et al. 2008 (lr 0.05). Deep MaxEnt: Wulfmeier et al. 2016, 2×32 ReLU MLP on standardised "
            "features, causal backward pass, lr 0.01, weight decay 1e-4, reward L2 1e-2. EVD = value of the "
            "optimal policy minus value of the greedy policy for the learned reward, both under the true reward.",
            "",
            table,
            "",
            header(command),
        ]
        (RESULTS / "tabular_maxent_evd.md").write_text("\n".join(text) + "\n")
        write_raw(
            "tabular_maxent_evd_raw.json",
            command,
            {
                "evd": {name: {str(n): v for n, v in per_n.items()} for name, per_n in results.items()},
                "uniform": uniform,
            },
        )


if __name__ == "__main__":
    main(_args)
