"""IQ-Learn from one demonstration, online and offline, beside BC from the same demonstration: expert-normalised score.

    python benchmarks/iq_learn.py                                   # Pendulum-v1 and CartPole-v1, seeds 0 1 2
    python benchmarks/iq_learn.py --envs CartPole-v1 --methods iq-offline bc --seeds 0
    python benchmarks/iq_learn.py --envs Hopper-v5 HalfCheetah-v5 Walker2d-v5 Ant-v5 --methods iq-online sqil dac
    python benchmarks/iq_learn.py --envs Hopper-v5 --methods dac --seeds 1   # one MuJoCo cell
    python benchmarks/iq_learn.py --envs Hopper-v5 HalfCheetah-v5 Walker2d-v5 Ant-v5 --methods iq-offline bc --offline
    python benchmarks/iq_learn.py --root ~/bench                    # keep everything elsewhere
    python benchmarks/iq_learn.py --render-only                     # re-render the tables from the finished cells

The MuJoCo cells (second table) are the IQ-Learn paper's one-demonstration setting (Garg et al. 2021,
arXiv:2106.12142, Table 3): online IQ-Learn, SQIL and DAC, 500k env steps each; without ``--seeds`` they run seeds
0 1 2 on Hopper-v5 and HalfCheetah-v5 and seed 0 on Walker2d-v5 and Ant-v5 (``SEEDS``). The table puts the paper's
returns beside ours as fractions of each side's own expert. With ``--offline`` the MuJoCo cells are the third table:
offline IQ-Learn beside BC from the same 1, 4 and 25 demonstrations (``--demos``; ``OFFLINE_COMMANDS``, seed 0
without ``--seeds``), the target being IQ-Learn above BC wherever BC is below 0.9.

Each env × method × seed is one cell (``benchmarks/_common.py``: ``Cells``), one command of ``recipes/iq_learn`` or
``recipes/bc`` (``COMMANDS``: the exact overrides), run in this process; a rerun of the same command skips the
finished cells and resumes a stopped one from its checkpoint. Every run uses the first demonstration of the shipped
expert's set only. The score is the mean of the run's final deterministic episodes on the env reward, 0 random and
1 the shipped expert. Writes ``<root>/iq_learn.md`` (the tables, with the commit, machine, load and wall time),
``<root>/iq_learn_mujoco.png`` (the MuJoCo cells' learning curves, once one has run) and ``<root>/iq_learn_raw.json``
(every cell's row, its command, the 1-minute load at its start). The tables are rendered
from the finished cells under the root and, for cells whose run directories are not there (``runs/`` is not kept in
git), from the rows of the raw JSON already written.
"""

from __future__ import annotations

import argparse
import json
import logging
import os
import statistics
import time
from pathlib import Path

from _common import (
    Cells,
    add_root_argument,
    cell_id,
    load_recipe,
    results_root,
    score_axes,
    stamp,
    stop_on_graceful,
    write_result,
)

from torchrl_irl.data import available_experts, load_metadata

NAME = "iq_learn"
#: the MuJoCo cells' learning curves, beside the tables
MUJOCO_PNG = f"{NAME}_mujoco.png"
ENVS = ("Pendulum-v1", "CartPole-v1")
METHODS = ("iq-offline", "iq-online", "bc")
_QUIET = ["eval_episodes=5", "final_eval_episodes=10", "checkpoint_interval=100000", "num_threads=1"]
#: (env, method) -> (recipe, overrides besides seed, log_dir, run_name, resume and progress)
COMMANDS: dict[tuple[str, str], tuple[str, list[str]]] = {
    # 1 Pendulum demo = 200 transitions: batches of 128 rows
    ("Pendulum-v1", "iq-offline"): (
        "iq_learn",
        ["env=Pendulum-v1", "num_demos=1", "batch_size=128", "num_steps=3000", "eval_interval=1000", *_QUIET],
    ),
    ("Pendulum-v1", "iq-online"): (
        "iq_learn",
        [
            "env=Pendulum-v1",
            "num_demos=1",
            "online=true",
            "value_loss=value",
            "regularizer=all",
            "alpha=0.05",
            "batch_size=128",
            "num_steps=6000",
            "eval_interval=2000",
            *_QUIET,
        ],
    ),
    ("Pendulum-v1", "bc"): (
        "bc",
        ["env=Pendulum-v1", "num_demos=1", "batch_size=128", "num_steps=5000", "eval_interval=1000000", *_QUIET],
    ),
    # 1 CartPole demo = 500 transitions
    ("CartPole-v1", "iq-offline"): (
        "iq_learn",
        ["env=CartPole-v1", "num_demos=1", "num_steps=300", "eval_interval=100", *_QUIET],
    ),
    ("CartPole-v1", "iq-online"): (
        "iq_learn",
        [
            "env=CartPole-v1",
            "num_demos=1",
            "online=true",
            "value_loss=value",
            "regularizer=all",
            "num_steps=10000",
            "eval_interval=2000",
            *_QUIET,
        ],
    ),
    ("CartPole-v1", "bc"): (
        "bc",
        ["env=CartPole-v1", "num_demos=1", "num_steps=5000", "eval_interval=1000000", *_QUIET],
    ),
}
MUJOCO_ENVS = ("Hopper-v5", "HalfCheetah-v5", "Walker2d-v5", "Ant-v5")
MUJOCO_METHODS = ("iq-online", "sqil", "dac")
#: env frames of every MuJoCo cell (the paper's one-demonstration runs: 500k env steps)
MUJOCO_FRAMES = 500_000
#: the seeds a cell runs without ``--seeds``: 3 on Pendulum, CartPole, Hopper and HalfCheetah, 1 on Walker2d and Ant
SEEDS: dict[str, tuple[int, ...]] = {
    **dict.fromkeys(ENVS, (0, 1, 2)),
    "Hopper-v5": (0, 1, 2),
    "HalfCheetah-v5": (0, 1, 2),
    "Walker2d-v5": (0,),
    "Ant-v5": (0,),
}
# evaluations every 25k frames (5 episodes), final 10 episodes, a checkpoint every 25k; 10k uniform random frames
# first (benchmarks/dac.py's MuJoCo warm-up); the paper's 1e6 replay holds every frame of a 500k run, as 500k does
_MUJOCO = [
    "num_demos=1",
    "init_random_frames=10000",
    f"buffer_size={MUJOCO_FRAMES}",
    "eval_interval=25000",
    "eval_episodes=5",
    "final_eval_episodes=10",
    "checkpoint_interval=25000",
    "num_threads=1",
]
#: the paper's MuJoCo script (Div99/IQ-Learn scripts/run_mujoco.sh): method.loss (value on HalfCheetah and Ant, v0 on
#: Hopper and Walker2d) and agent.init_temp (0.01, Ant 0.001), the SAC temperature (fixed here: ``alpha``)
_IQ_MUJOCO = {
    "Hopper-v5": ("v0", 0.01),
    "HalfCheetah-v5": ("value", 0.01),
    "Walker2d-v5": ("v0", 0.01),
    "Ant-v5": ("value", 0.001),
}
for _env, (_loss, _alpha) in _IQ_MUJOCO.items():
    # method.regularize=True: the chi2 term on expert and agent rows; 256x256 SAC networks, batch 256 (per side),
    # critic lr 3e-4, actor lr 3e-5
    COMMANDS[(_env, "iq-online")] = (
        "iq_learn",
        [
            f"env={_env}",
            "online=true",
            f"value_loss={_loss}",
            "regularizer=all",
            f"alpha={_alpha}",
            "actor_lr=3e-5",
            "critic_lr=3e-4",
            "hidden_sizes=[256,256]",
            "batch_size=256",
            f"num_steps={MUJOCO_FRAMES}",
            *_MUJOCO,
        ],
    )
    # SAC on the balanced replay: 256x256, lr 3e-4, batch 256 (the recipe's defaults are sized for Pendulum)
    COMMANDS[(_env, "sqil")] = (
        "sqil",
        [
            f"env={_env}",
            "hidden_sizes=[256,256]",
            "lr=3e-4",
            "batch_size=256",
            f"total_frames={MUJOCO_FRAMES}",
            *_MUJOCO,
        ],
    )
    # the recipe's defaults are DAC's MuJoCo ones (256x256 SAC, lr 3e-4, batch 256); the rest as benchmarks/dac.py
    COMMANDS[(_env, "dac")] = (
        "dac",
        [
            f"env={_env}",
            "hidden_sizes=[256,256]",
            "lr=3e-4",
            "batch_size=256",
            f"total_frames={MUJOCO_FRAMES}",
            *_MUJOCO,
        ],
    )
#: offline MuJoCo cells: IQ-Learn from the demonstrations alone beside BC from the same ones
OFFLINE_METHODS = ("iq-offline", "bc")
OFFLINE_DEMOS = (1, 4, 25)
#: gradient steps of an offline IQ-Learn cell (BC: 10k, benchmarks/bc.py's MuJoCo setting)
OFFLINE_STEPS = 100_000
#: the seeds an offline cell runs without ``--seeds``
OFFLINE_SEEDS = (0,)
#: (env, method, demos) -> (recipe, overrides besides seed and the run keys)
OFFLINE_COMMANDS: dict[tuple[str, str, int], tuple[str, list[str]]] = {}
for _env, (_loss, _alpha) in _IQ_MUJOCO.items():
    for _n in OFFLINE_DEMOS:
        # the online cells' networks, rates and temperature; the value term over expert states (the paper's offline
        # value_expert), the chi2 term on them; an evaluation every 10k gradient steps
        OFFLINE_COMMANDS[(_env, "iq-offline", _n)] = (
            "iq_learn",
            [
                f"env={_env}",
                f"num_demos={_n}",
                "online=false",
                "value_loss=value_expert",
                "regularizer=expert",
                f"alpha={_alpha}",
                "actor_lr=3e-5",
                "critic_lr=3e-4",
                "hidden_sizes=[256,256]",
                "batch_size=256",
                f"num_steps={OFFLINE_STEPS}",
                "log_interval=1000",
                "eval_interval=10000",
                "eval_episodes=5",
                "final_eval_episodes=10",
                "checkpoint_interval=10000",
                "num_threads=1",
            ],
        )
        OFFLINE_COMMANDS[(_env, "bc", _n)] = (
            "bc",
            [
                f"env={_env}",
                f"num_demos={_n}",
                "num_steps=10000",
                "eval_interval=1000000",
                "final_eval_episodes=10",
                "num_threads=1",
            ],
        )
#: the IQ-Learn paper's Table 3, one demonstration: (its expert's return, {method: its return}); raw returns, as the
#: paper reports them (SQIL has no number there)
PAPER: dict[str, tuple[float, dict[str, float]]] = {
    "Hopper-v5": (3533, {"iq-online": 3546, "dac": 3305}),
    "HalfCheetah-v5": (5098, {"iq-online": 5077, "dac": 4081}),
    "Walker2d-v5": (5275, {"iq-online": 5134, "dac": 4108}),
    "Ant-v5": (4700, {"iq-online": 4363, "dac": 1438}),
}
#: why a row below 0.9 misses, as measured (rendered under the table; the numbers themselves come from the cells)
CAUSES: dict[tuple[str, str], str] = {
    ("Pendulum-v1", "iq-offline"): (
        "one demonstration (200 states) does not cover Pendulum's state space. On those states the actor reproduces "
        "the expert's actions (mean error 0.06 of a range of 4, `benchmarks/iq_learn_offline_diag.py`), so the "
        "Q-function is not exploited off the expert's actions there; on the states of demonstrations it never saw "
        "the error is 0.20 and the swing-up fails. No lever tried (value_loss=v0, no target network, alpha=0.001, "
        "a BC term bc_coef=0.1-100, 256x256 networks) reached BC (docs/algorithms/iq_learn.md, offline continuous "
        "control)"
    ),
    ("Pendulum-v1", "iq-online"): (
        "the budget, as far as measured: 6000 env frames from one demonstration; the evaluations still rise on "
        "seeds 0 and 1 (0.18 to 0.43, 0.12 to 0.38 from 4000 to 6000 frames) and are flat on seed 2 (0.34, 0.35). "
        "The 10-demonstration check of tests/recipes/iq_learn reaches 0.96-1.04 at 15000 frames"
    ),
    ("CartPole-v1", "iq-online"): (
        "seed-dependent and not diagnosed further: seed 2 reaches 1.0 from 6000 frames on, seed 1 only at the last "
        "evaluation, seed 0 rises to 0.2 and falls back (eval_curve in the raw rows). The online settings "
        "(alpha=0.01, batch_size=256 per side, utd_ratio=1, 64x64 soft-Q network) are the offline ones, not tuned "
        "for the online variant"
    ),
}


def _cell(env: str, method: str, seed: int, demos: int = 1) -> str:
    return cell_id(NAME, env, method, f"{demos}demo", f"seed{seed}")


def _spec(env: str, method: str, demos: int | None = None) -> tuple[str, list[str]]:
    """(recipe, overrides) of a cell: the offline MuJoCo table's when ``demos`` is given, else the one-demo ones."""
    return OFFLINE_COMMANDS[(env, method, demos)] if demos is not None else COMMANDS[(env, method)]


def _command(env: str, method: str, demos: int | None = None) -> str:
    recipe, overrides = _spec(env, method, demos)
    return f"python recipes/{recipe}/train.py " + " ".join(overrides)


def _run_cell(cells: Cells, cell: str, recipe, *, env: str, method: str, seed: int, demos: int | None = None) -> dict:
    """One cell: the recipe's run in the cell's directory (resumed from its checkpoint if it has one), its row."""
    load = os.getloadavg()[0]
    overrides = [*_spec(env, method, demos)[1], f"seed={seed}", "progress=false", *cells.recipe_args(cell)]
    s = stop_on_graceful(lambda: recipe.main(overrides))
    return {
        "env": env,
        "method": method,
        "seed": seed,
        "num_demos": s["num_demos"],
        "demo_transitions": s["demo_transitions"],
        "normalized_score": s["normalized_score"],
        # iq_learn and bc name it final_return_mean, sqil and dac final_eval_return
        "final_return_mean": s["final_return_mean"] if "final_return_mean" in s else s["final_eval_return"],
        "expert_return_mean": s.get("expert_return_mean"),
        "env_steps": s["env_steps"],
        "steps": s["steps"] if "steps" in s else s["env_steps"],
        "eval_curve": s.get("eval_curve", []),
        "command": _command(env, method, demos),
        "table": "offline" if demos is not None else "one-demo",
        "load_1min": load,
    }


def render(rows: list[dict], *, invocation_s: float | None) -> str:
    """The tables: the Pendulum/CartPole one (``ENVS`` x ``METHODS``) from its rows, then the MuJoCo one-demo one
    (``MUJOCO_ENVS`` x ``MUJOCO_METHODS``), whose cells not run yet are rows that say so."""
    offline = [r for r in rows if _is_offline(r)]
    rows = [r for r in rows if not _is_offline(r)]
    small = [r for r in rows if r["env"] in ENVS and r["method"] in METHODS]
    mujoco = [r for r in rows if r["env"] in MUJOCO_ENVS and r["method"] in MUJOCO_METHODS]
    text = _render_small(small, invocation_s=invocation_s) if small else ""
    text += ("\n" if text else "") + _render_mujoco(mujoco, invocation_s=invocation_s)
    return text + "\n" + _render_offline(offline, invocation_s=invocation_s)


def _scores(rows: list[dict]) -> str:
    return ", ".join(f"{r['normalized_score']:.3f}" for r in rows)


def _is_offline(row: dict) -> bool:
    return row.get("table") == "offline"


def _render_offline(rows: list[dict], *, invocation_s: float | None) -> str:
    """Offline IQ-Learn beside BC from the same 1, 4 and 25 demonstrations; cells not run yet say so."""
    lines = [
        "### Offline IQ-Learn beside BC on MuJoCo, from the same 1, 4 and 25 demonstrations",
        "",
        "| env | demos | BC | offline IQ-Learn | IQ-Learn above BC | our expert's return |",
        "|---|---|---|---|---|---|",
    ]
    for env in MUJOCO_ENVS:
        for n in OFFLINE_DEMOS:
            got = {
                m: sorted((r for r in rows if (r["env"], r["method"], r["num_demos"]) == (env, m, n)),
                          key=lambda r: r["seed"])
                for m in OFFLINE_METHODS
            }  # fmt: skip
            means = {m: statistics.mean(r["normalized_score"] for r in v) if v else None for m, v in got.items()}
            cells = ["not run yet" if not v else f"{means[m]:.3f} ({_scores(v)})" for m, v in got.items()]
            bc, iq = means["bc"], means["iq-offline"]
            verdict = "—" if bc is None or iq is None else ("yes" if iq > bc else "**no**")
            if verdict == "**no**" and bc >= 0.9:
                verdict = "no (BC ≥ 0.9: no target)"
            expert = _expert_return(env, [r for v in got.values() for r in v])
            lines.append(f"| {env} | {n} | {cells[1]} | {cells[0]} | {verdict} | {expert:.0f} |")
    lines += [
        "",
        "Expert-normalised final scores (10 deterministic episodes; 0 random, 1 the shipped expert), mean (per seed). "
        f"Target: offline IQ-Learn above BC in every cell where BC is below 0.9. Seeds {', '.join(map(str, OFFLINE_SEEDS))}"
        f" unless the row lists more; offline IQ-Learn {OFFLINE_STEPS // 1000}k gradient steps, BC 10k. Commands (each "
        "cell adds `seed=<s>` and its run directory), for every env and demo count `<n>`:",
        "",
    ]
    for method in OFFLINE_METHODS:
        example = " ".join(_spec("Hopper-v5", method, 1)[1]).replace("env=Hopper-v5", "env=<env>")
        lines.append(f"- {method}: `python recipes/{_spec('Hopper-v5', method, 1)[0]}/train.py "
                     f"{example.replace('num_demos=1', 'num_demos=<n>')}`")  # fmt: skip
    lines.append("  (IQ-Learn's `alpha` is the online cells': 0.001 on Ant-v5, else 0.01)")
    lines += ["", _footer(rows, invocation_s) if rows else f"No cell run yet. Rendered at {stamp()}.", ""]
    return "\n".join(lines)


def _footer(rows: list[dict], invocation_s: float | None) -> str:
    commits = sorted({r["cell"]["commit"] for r in rows})
    cpus = sorted({f"{r['cell']['machine']['cpu']}, {r['cell']['machine']['cores']} cores" for r in rows})
    loads = [r["load_1min"] for r in rows]
    spent = "" if invocation_s is None else f"; wall time of this invocation {invocation_s:.0f} s"
    return (
        f"Cells measured at commit(s) {', '.join(f'`{c}`' for c in commits)} on {'; '.join(cpus)}; 1-minute load "
        f"at the start of the runs {min(loads):.1f}-{max(loads):.1f} (a shared 2-core machine: wall times are "
        f"inflated by the load). Rendered at {stamp()}{spent}."
    )


def _render_small(rows: list[dict], *, invocation_s: float | None) -> str:
    lines = [
        "### IQ-Learn from one demonstration, online and offline, beside BC (expert-normalised final score)",
        "",
        "| env | method | command | seeds | scores | mean | env steps | wall time per run |",
        "|---|---|---|---|---|---|---|---|",
    ]
    misses = []
    for env in ENVS:
        for method in METHODS:
            got = sorted((r for r in rows if (r["env"], r["method"]) == (env, method)), key=lambda r: r["seed"])
            if not got:
                continue
            scores = [r["normalized_score"] for r in got]
            mean = statistics.mean(scores)
            wall = statistics.mean(r["cell"]["wall_time_s"] for r in got) / 60
            lines.append(
                f"| {env} | {method} | `{got[0]['command']}` | {', '.join(str(r['seed']) for r in got)} | "
                f"{', '.join(f'{s:.3f}' for s in scores)} | {mean:.3f} | {got[0]['env_steps']} | {wall:.1f} min |"
            )
            if method != "bc" and mean < 0.9 and (env, method) in CAUSES:
                misses.append(f"- {env} {method} ({mean:.2f}): {CAUSES[(env, method)]}")
    if misses:
        lines += ["", "Below 0.9, as measured:", "", *misses]
    lines += ["", _footer(rows, invocation_s), ""]
    return "\n".join(lines)


def _expert_return(env: str, rows: list[dict]) -> float:
    """The shipped expert's return that scored ``rows`` (the rows' own, else the shipped metadata's)."""
    got = [r["expert_return_mean"] for r in rows if r.get("expert_return_mean") is not None]
    return got[0] if got else float(load_metadata(env)["expert_return_mean"])


def _render_mujoco(rows: list[dict], *, invocation_s: float | None) -> str:
    lines = [
        f"### Online IQ-Learn, SQIL and DAC from one demonstration on MuJoCo, {MUJOCO_FRAMES // 1000}k env steps, "
        "beside the IQ-Learn paper",
        "",
        "| env | method | seeds | scores | mean | our expert's return | paper's return (its expert's) "
        "| paper's fraction of its expert | env steps | wall time per run |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    for env in MUJOCO_ENVS:
        paper_expert, paper = PAPER[env]
        for method in MUJOCO_METHODS:
            got = sorted((r for r in rows if (r["env"], r["method"]) == (env, method)), key=lambda r: r["seed"])
            expert = _expert_return(env, got)
            theirs = paper.get(method)
            paper_cols = (
                f"{theirs:.0f} ({paper_expert:.0f}) | {theirs / paper_expert:.2f}" if theirs is not None else "— | —"
            )
            missing = [s for s in SEEDS[env] if s not in {r["seed"] for r in got}]
            if not got:
                seeds = ", ".join(str(s) for s in SEEDS[env])
                lines.append(
                    f"| {env} | {method} | {seeds} | not run yet | — | {expert:.0f} | {paper_cols} | "
                    f"{MUJOCO_FRAMES} | — |"
                )
                continue
            scores = [r["normalized_score"] for r in got]
            seeds = ", ".join(str(r["seed"]) for r in got)
            if missing:
                seeds += f" ({', '.join(str(s) for s in missing)}: not run yet)"
            wall = statistics.mean(r["cell"]["wall_time_s"] for r in got) / 60
            lines.append(
                f"| {env} | {method} | {seeds} | {', '.join(f'{s:.3f}' for s in scores)} | "
                f"{statistics.mean(scores):.3f} | {expert:.0f} | {paper_cols} | "
                f"{', '.join(sorted({str(r['env_steps']) for r in got}))} | {wall:.1f} min |"
            )
    lines += [
        "",
        "Our scores are expert-normalised (0 random, 1 the shipped expert, whose return is beside them). The paper "
        "reports raw returns (Garg et al. 2021, arXiv:2106.12142, Table 3, one demonstration; its own SAC experts "
        "on the v2 envs): its fraction is its return over its expert's return, not random-normalised, and it has "
        "no SQIL number there. Target: 0.9 of the expert on every env.",
        "",
        "Commands (each cell adds `seed=<s>` and its run directory):",
        "",
    ]
    for env in MUJOCO_ENVS:
        for method in MUJOCO_METHODS:
            lines.append(f"- {env} {method}: `{_command(env, method)}`")
    if any(r.get("eval_curve") for r in rows):
        lines += ["", f"![learning curves of the one-demonstration cells]({MUJOCO_PNG})"]
    lines += ["", _footer(rows, invocation_s) if rows else f"No cell run yet. Rendered at {stamp()}.", ""]
    return "\n".join(lines)


def plot_mujoco(rows: list[dict], path: Path) -> Path | None:
    """Expert-normalised evaluation score vs env steps of every MuJoCo cell that has a curve: one panel per env, one
    colour per method, one line per seed. ``None`` without such a cell (or without matplotlib)."""
    rows = [r for r in rows if r["env"] in MUJOCO_ENVS and r["method"] in MUJOCO_METHODS and r.get("eval_curve")]
    if not rows:
        return None
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:
        logging.warning("matplotlib not installed: no learning-curve plot (pip install matplotlib).")
        return None
    envs = [e for e in MUJOCO_ENVS if any(r["env"] == e for r in rows)]
    fig, axes = plt.subplots(1, len(envs), figsize=(5 * len(envs), 4), squeeze=False)
    for ax, env in zip(axes[0], envs, strict=True):
        for i, method in enumerate(MUJOCO_METHODS):
            runs = sorted((r for r in rows if (r["env"], r["method"]) == (env, method)), key=lambda r: r["seed"])
            for j, r in enumerate(runs):
                xs, _, ys = zip(*r["eval_curve"], strict=True)
                label = f"{method} ({len(runs)} seed{'s' if len(runs) > 1 else ''})" if j == 0 else None
                ax.plot(xs, ys, color=f"C{i}", lw=1.2, alpha=0.8, label=label)
        score_axes(ax, f"{env}, 1 demonstration")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def _pairs_error(envs: list[str], methods: list[str], offline: bool = False) -> str | None:
    """One line naming the (env, method) pairs asked for that have no command, or None."""
    if offline:
        missing = [f"{e}/{m}" for e in envs for m in methods if (e, m, OFFLINE_DEMOS[0]) not in OFFLINE_COMMANDS]
        if not missing:
            return None
        return (
            f"--offline: no command for {', '.join(missing)}; expected {'/'.join(MUJOCO_ENVS)} with "
            f"{'/'.join(OFFLINE_METHODS)}."
        )
    missing = [f"{e}/{m}" for e in envs for m in methods if (e, m) not in COMMANDS]
    if not missing:
        return None
    return (
        f"--envs/--methods: no command for {', '.join(missing)}; expected {'/'.join(ENVS)} with "
        f"{'/'.join(METHODS)}, or {'/'.join(MUJOCO_ENVS)} with {'/'.join(MUJOCO_METHODS)} (with --offline: "
        f"{'/'.join(OFFLINE_METHODS)}). Fix: run the groups as separate invocations."
    )


def _rows(cells: Cells, root) -> list[dict]:
    """The finished cells' rows, and the raw JSON's rows of cells whose directories are not under the root."""
    rows = cells.rows()
    have = {r["cell"]["id"] for r in rows}
    raw = root / f"{NAME}_raw.json"
    if raw.exists():
        rows += [r for r in json.loads(raw.read_text()) if r["cell"]["id"] not in have]
    known = [
        r for r in rows
        if ((r["env"], r["method"], r["num_demos"]) in OFFLINE_COMMANDS if _is_offline(r)
            else (r["env"], r["method"]) in COMMANDS)
    ]  # fmt: skip
    return sorted(known, key=lambda r: r["cell"]["id"])


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--envs", nargs="+", choices=ENVS + MUJOCO_ENVS, default=list(ENVS))
    p.add_argument(
        "--methods", nargs="+", choices=tuple(dict.fromkeys(METHODS + MUJOCO_METHODS)), default=list(METHODS)
    )
    p.add_argument(
        "--seeds",
        nargs="+",
        type=int,
        default=None,
        help="default: SEEDS of each env (0 1 2; 0 on Walker2d-v5 and Ant-v5)",
    )
    p.add_argument(
        "--offline",
        action="store_true",
        help=f"the offline MuJoCo table: --methods {' '.join(OFFLINE_METHODS)} on MuJoCo envs, from --demos",
    )
    p.add_argument("--demos", nargs="+", type=int, choices=OFFLINE_DEMOS, default=list(OFFLINE_DEMOS))
    p.add_argument("--render-only", action="store_true", help="re-render the tables from the finished cells")
    add_root_argument(p)
    a = p.parse_args(argv)
    if not a.render_only and (error := _pairs_error(a.envs, a.methods, a.offline)) is not None:
        p.error(error)
    root = results_root(a.root)
    cells = Cells(NAME, root)
    t0 = time.perf_counter()
    if not a.render_only:
        shipped = available_experts()
        recipes = {}
        for env in a.envs:
            if env not in shipped:
                logging.warning("skipping %s: no shipped expert", env)
                continue
            for method in a.methods:
                for demos in a.demos if a.offline else [None]:
                    recipe = _spec(env, method, demos)[0]
                    mod = recipes.setdefault(recipe, load_recipe(recipe))
                    seeds = a.seeds if a.seeds is not None else (OFFLINE_SEEDS if a.offline else SEEDS[env])
                    for seed in seeds:
                        cell = _cell(env, method, seed, demos or 1)
                        key = {"env": env, "method": method, "seed": seed, **({"demos": demos} if demos else {})}
                        row = cells.run(cell, lambda _, m=mod, k=key, c=cell: _run_cell(cells, c, m, **k), key=key)
                        logging.warning("%s %s seed %d: %.3f", cell, method, seed, row["normalized_score"])
    raw = _rows(cells, root)
    elapsed = None if a.render_only else time.perf_counter() - t0
    plot_mujoco(raw, root / MUJOCO_PNG)
    write_result(f"{NAME}.md", render(raw, invocation_s=elapsed), root)
    write_result(f"{NAME}_raw.json", json.dumps(raw, indent=1, default=float) + "\n", root)
    return 0


if __name__ == "__main__":
    logging.basicConfig(level=logging.WARNING)
    raise SystemExit(main())
