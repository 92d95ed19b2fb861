"""Re-use and transfer of learned rewards (AIRL, Fu et al. 2018, arXiv:1710.11248, the transfer table).

    python benchmarks/reward_transfer.py                                  # Pendulum-v1, seed 0, pole 1.5x heavier
    python benchmarks/reward_transfer.py --seeds 0 1 2 --root ~/bench   # a rerun continues where it stopped
    python benchmarks/reward_transfer.py --seeds 0 1 2 --sources "AIRL g(s)" --same-env-only --out reward_transfer_seeds
    python benchmarks/reward_transfer.py --env HalfCheetah-v5 --dynamics gear:bthigh=0 --retrain-frames 1000000 \
        --sources "AIRL g(s)" GAIL "AIRL g(s, a)" --log-root runs/reward_transfer_hc \
        --out reward_transfer_halfcheetah                                 # back thigh disabled (AIRL's disabled ant)
    python benchmarks/reward_transfer.py --env HalfCheetah-v5 --dynamics gear:bthigh=0 --retrain-frames 1000000 \
        --sources "IQ-Learn r_Q" --source-run "IQ-Learn r_Q=<run dir>" --out reward_transfer_halfcheetah_iq

For each seed: three IRL runs with the recipe defaults (AIRL ``state_only=true``: ``g(s)``; AIRL
``state_only=false``: ``g(s, a)``; GAIL: ``−log(1 − D(s, a))``), then, on the env as it was (re-use) and on the env
with changed dynamics (``--dynamics``, transfer), a fresh policy trained from scratch on each reward *alone*
(``recipes/reward_transfer/train.py reward_from=<run>``, AIRL's policy settings, MaxEnt RL with
``entropy_alpha=--alpha``; the AIRL ``g(s)`` reward also with plain RL, ``entropy_alpha=0``, the contrast), beside
TRPO on the changed env's true reward (``recipes/trpo/train.py dynamics=...``). IQ-Learn's source is its own
recipe (``r_Q(s, a) = Q(s, a) − γ E V(s')``, form ``f``) with the settings of ``benchmarks/iq_learn.py``'s online
cells (one demonstration); ``--source-run NAME=<run dir>`` takes a source's reward from a finished run of the same
recipe, env and seed instead of training it again (its summary.json is read and checked, and the row says so).

Per-env settings (``ENV_SETTINGS``): Pendulum-v1 uses the recipe defaults (AIRL's Pendulum settings). On
HalfCheetah-v5 the source runs take the adversarial benchmark's overrides (``benchmarks/adversarial.py``
``ENV_OVERRIDES``) with TRPO, 25 demos and 1M env steps, and the fresh and true-reward policies the same policy
settings; MaxEnt ``α`` defaults to 0.05 there (0.3 / 6 action dimensions: the same ``α·E[−log π]`` per step at the
start as Pendulum's 0.3 with one) and the plain-RL contrast row is skipped (one run fewer per setting).

Run order: the true-reward references first, then each source with its fresh policies on the changed env, then the
re-use column: an interrupted run leaves the transfer cells of the first sources.

Reported: the final deterministic policy's true return, normalised as ``(R − R_random) / (R_ref − R_random)``:
on the unchanged env ``R_ref`` is the shipped expert's return; on the changed env (where no expert exists) it is the
true-reward TRPO policy of the same seed on the changed env, and ``R_random`` a uniform-random policy there. The
table goes to ``<root>/<out>.md`` (the results root: ``--root``, else ``$TORCHRL_IRL_BENCH_ROOT``, else
``benchmarks/results``) with the commit and machine, every summary to ``<out>_raw.json`` (written after each run).
Every run is one cell (``benchmarks/_common.py``) under ``--log-root`` (default ``<root>/runs/<out>``): a rerun of
the same command skips the finished cells and resumes a stopped one from its checkpoint.
"""

from __future__ import annotations

import argparse
import json
import logging
import os
import time
from pathlib import Path

from _common import Cells, add_root_argument, commit, load_recipe, machine, mean_std, results_root, stamp, write_result
from adversarial import ENV_OVERRIDES
from iq_learn import COMMANDS as IQ_COMMANDS

from torchrl_irl.data import load_expert, load_metadata
from torchrl_irl.envs import make_env
from torchrl_irl.eval import evaluate, normalized_score

# The AIRL recipe's Pendulum policy settings (the reward_transfer defaults), for the true-reward TRPO reference too.
POLICY = ["gamma=0.95", "gae_lambda=0.95", "num_envs=8", "frames_per_batch=2048", "max_kl=0.02", "init_log_std=0.0"]
# DAC (off-policy, SAC) with AIRL's discriminator: the settings of its seeded learning check
# (tests/recipes/dac/test_dac_recipe.py::test_dac_airl_learns_pendulum_quickly, 3000 env steps), not the recipe default.
DAC_AIRL = ["discriminator=airl", "state_only=true", "num_demos=4", "total_frames=3000", "init_random_frames=500"]
DAC_AIRL += ["hidden_sizes=[64,64]", "batch_size=128", "discriminator_batch_size=128", "lr=1e-3", "buffer_size=3000"]
DAC_AIRL += ["eval_interval=100000", "final_eval_episodes=5", "checkpoint_interval=100000"]
PLAIN_RL_CONTRAST = ("AIRL g(s)", "DAC-AIRL g(s)")  # also retrained with plain RL (entropy_alpha=0)
# Per env: overrides of the source IRL runs, of every fresh policy (reward_transfer) and of the true-reward TRPO
# reference; MaxEnt alpha default; whether the plain-RL contrast rows run. Pendulum-v1: the recipe defaults.
_HC_POLICY = ["gamma=0.99", "gae_lambda=0.95", "max_kl=0.01", "num_envs=8", "frames_per_batch=2048"]
_HC_SOURCE = [*ENV_OVERRIDES["HalfCheetah-v5"], "policy_optimizer=trpo", "num_demos=25", "total_frames=1000000"]
ENV_SETTINGS = {
    "Pendulum-v1": {"source": [], "fresh": [], "true": POLICY, "alpha": 0.3, "plain_rl_contrast": True},
    "HalfCheetah-v5": {
        "source": [*_HC_SOURCE, "eval_interval=100000", "checkpoint_interval=100000"],
        "fresh": _HC_POLICY,
        "true": [*_HC_POLICY, "init_log_std=0.0"],
        "alpha": 0.05,
        "plain_rl_contrast": False,
    },
}
SOURCES = {  # name -> (recipe, overrides, reward form a fresh policy trains on)
    "AIRL g(s)": ("airl", ["state_only=true"], "g"),
    "AIRL g(s, a)": ("airl", ["state_only=false"], "g"),
    "GAIL": ("gail", [], "gail"),
    "DAC-AIRL g(s)": ("dac", DAC_AIRL, "g"),
    "IQ-Learn r_Q": ("iq_learn", [], "f"),
}
#: the sources measured without --sources (the AIRL paper's table and DAC's row)
DEFAULT_SOURCES = ["AIRL g(s)", "AIRL g(s, a)", "GAIL", "DAC-AIRL g(s)"]
#: sources that bring their own per-env settings instead of ENV_SETTINGS' "source" (an adversarial run's keys)
OWN_SETTINGS = {"IQ-Learn r_Q": "iq-online"}


def source_overrides(name: str, env: str, env_settings: dict) -> list[str]:
    """The overrides of source ``name``'s run on ``env`` (besides ``env=`` and ``seed=``)."""
    recipe, overrides, _ = SOURCES[name]
    if name not in OWN_SETTINGS:
        return [*overrides, *env_settings["source"]]
    _, own = IQ_COMMANDS[(env, OWN_SETTINGS[name])]
    return [*overrides, *(o for o in own if not o.startswith("env="))]


def final_return(summary: dict) -> float:
    """A run's final evaluation return (IQ-Learn's summary names it ``final_return_mean``)."""
    return summary["final_eval_return"] if "final_eval_return" in summary else summary["final_return_mean"]


def parse_source_runs(values: list[str], env: str) -> dict[str, Path]:
    """``--source-run NAME=DIR`` → {name: run dir}, each checked: a known source, a finished run of its recipe on
    ``env`` (summary.json with algo and env)."""
    runs: dict[str, Path] = {}
    for value in values:
        name, sep, path = value.partition("=")
        if not sep or name not in SOURCES:
            raise SystemExit(f"--source-run {value!r}: expected NAME=<run dir> with NAME one of {list(SOURCES)}.")
        run = Path(path).expanduser()
        summary_file = run / "summary.json"
        if not summary_file.is_file():
            raise SystemExit(f"--source-run {name}: {summary_file} not found; give a finished run's directory.")
        summary = json.loads(summary_file.read_text())
        recipe = SOURCES[name][0]
        if summary.get("algo") != recipe or summary.get("env") != env:
            raise SystemExit(
                f"--source-run {name}: {run} is a {summary.get('algo')} run on {summary.get('env')}, expected "
                f"{recipe} on {env}."
            )
        runs[name] = run
    return runs


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--env", default="Pendulum-v1")
    parser.add_argument("--dynamics", default="m=1.5", help="the changed env (torchrl_irl.physics.parse_dynamics)")
    parser.add_argument("--seeds", type=int, nargs="+", default=[0])
    parser.add_argument("--alpha", type=float, default=None, help="MaxEnt temperature (default: per env, 0.3)")
    parser.add_argument("--retrain-frames", type=int, default=368640, help="each fresh policy's env steps")
    parser.add_argument("--log-root", default=None, help="where the runs (cells) live; default <root>/runs/<out>")
    parser.add_argument(
        "--reuse",
        action="store_true",
        help="also keep runs of the layout before cells (<log-root>/<run>/<algo>_<env>_seed<seed>/summary.json)",
    )
    add_root_argument(parser)
    parser.add_argument("--sources", nargs="+", default=DEFAULT_SOURCES, choices=list(SOURCES), help="rewards measured")
    parser.add_argument(
        "--source-run",
        nargs="+",
        default=[],
        metavar="NAME=DIR",
        help="take a source's reward from this finished run (same recipe, env and seed) instead of training it",
    )
    parser.add_argument("--same-env-only", action="store_true", help="re-use only (no changed-dynamics column)")
    parser.add_argument("--out", default="reward_transfer")
    parser.add_argument(
        "--true-same-env", action="store_true", help="also TRPO on the unchanged env's true reward (a same-env row)"
    )
    args = parser.parse_args()
    if args.env not in ENV_SETTINGS:
        parser.error(f"--env {args.env}: no per-env settings; expected one of {list(ENV_SETTINGS)} (ENV_SETTINGS).")
    env_settings = ENV_SETTINGS[args.env]
    if args.alpha is None:
        args.alpha = env_settings["alpha"]

    def alphas(name: str) -> tuple[float, ...]:
        plain = name in PLAIN_RL_CONTRAST and env_settings["plain_rl_contrast"]
        return (0.0, args.alpha) if plain else (args.alpha,)

    sources_measured = {name: SOURCES[name] for name in args.sources}
    source_runs = parse_source_runs(args.source_run, args.env)
    logging.basicConfig(level=logging.WARNING)
    results = results_root(args.root)
    cells = Cells(args.out, results, directory=Path(args.log_root) if args.log_root else None)
    root = cells.dir
    raw_path = results / f"{args.out}_raw.json"
    meta = load_metadata(args.env)
    budget = [f"total_frames={args.retrain_frames}", f"eval_interval={args.retrain_frames}", "progress=false"]
    rows: list[dict] = []
    settings = {"same env": ""}
    if not args.same_env_only:
        settings[f"changed: {args.dynamics}"] = args.dynamics

    def run(recipe: str, overrides: list[str], log_dir: Path, algo: str) -> dict:
        """The run of cell ``log_dir.name``; its run directory is ``run_dir(log_dir)``."""
        legacy = log_dir / f"{algo}_{args.env}_seed{seed}" / "summary.json"
        if args.reuse and legacy.exists():  # measured by an earlier invocation: its commit is in the summary's run
            return {**json.loads(legacy.read_text()), "reused_from": str(legacy)}

        def go(_: Path) -> dict:
            t0 = time.perf_counter()
            out = load_recipe(recipe).main([*overrides, *cells.recipe_args(log_dir.name)])
            logging.warning("%s %s: %.0f s", recipe, " ".join(overrides), time.perf_counter() - t0)
            return out

        return cells.run(log_dir.name, go, key={"recipe": recipe, "overrides": overrides})

    def run_dir(log_dir: Path) -> Path:
        legacy = log_dir / f"{log_dir.name.split('_')[1]}_{args.env}_seed{seed}"
        return legacy if args.reuse and (legacy / "summary.json").exists() else cells.run_dir(log_dir.name)

    def record(**row) -> None:
        rows.append({**row, "load_avg_1m": os.getloadavg()[0]})
        rendered = {"commit": commit(), "machine": machine(), "args": vars(args), "rows": rows}
        write_result(raw_path.name, json.dumps(rendered, indent=2, default=float), results)

    def env_args(dynamics: str, seed: int) -> tuple[str, list[str]]:
        tag = dynamics.replace("=", "").replace(",", "_").replace(":", "_") or "same"
        return tag, [f"env={args.env}", f"seed={seed}", f"dynamics={dynamics}"]

    def fresh(name: str, setting: str, dynamics: str, seed: int, sources: dict, random_return: float) -> None:
        tag, overrides = env_args(dynamics, seed)
        for alpha in alphas(name):
            log_dir = root / f"fresh_{tag}_{name.replace(' ', '').replace(',', '')}_a{alpha}_seed{seed}"
            reward = [f"reward_from={sources[name]}", f"reward_form={sources_measured[name][2]}"]
            summary = run(
                "reward_transfer",
                [*overrides, *reward, *env_settings["fresh"], f"entropy_alpha={alpha}", *budget],
                log_dir,
                "reward_transfer",
            )
            record(
                kind="fresh",
                setting=setting,
                source=name,
                alpha=alpha,
                seed=seed,
                random_return=random_return,
                summary=summary,
            )

    for seed in args.seeds:
        random_returns = {
            dynamics: evaluate(None, make_env(args.env, dynamics=dynamics), num_episodes=20, seed=seed).mean_return
            for dynamics in settings.values()
        }
        for setting, dynamics in settings.items():  # the shipped expert's own policy on the changed body
            if dynamics:
                changed = make_env(args.env, dynamics=dynamics)
                result = evaluate(load_expert(args.env, env=changed), changed, num_episodes=10, seed=seed)
                record(kind="expert", setting=setting, seed=seed, final_eval_return=result.mean_return)

        for setting, dynamics in settings.items():  # the reference of a changed env (the unchanged one: the expert)
            if dynamics or args.true_same_env:
                tag, overrides = env_args(dynamics, seed)
                true = run(
                    "trpo", [*overrides, *env_settings["true"], *budget], root / f"true_{tag}_seed{seed}", "trpo"
                )
                record(kind="true", setting=setting, seed=seed, random_return=random_returns[dynamics], summary=true)

        sources = {}

        for name, (recipe, overrides, _) in sources_measured.items():
            given = source_runs.get(name)
            if given is not None and json.loads((given / "summary.json").read_text()).get("seed") == seed:
                summary = {**json.loads((given / "summary.json").read_text()), "reused_from": str(given)}
                sources[name] = given
            else:
                tag = "dac_airl_state_only" if overrides is DAC_AIRL else ("_".join(overrides) or "default")
                log_dir = root / f"src_{recipe}_{tag}_seed{seed}"
                src_args = [
                    f"env={args.env}", f"seed={seed}", *source_overrides(name, args.env, env_settings), "progress=false"
                ]  # fmt: skip
                summary = run(recipe, src_args, log_dir, recipe)
                sources[name] = run_dir(log_dir)
            record(kind="source", source=name, seed=seed, summary=summary)
            for setting, dynamics in settings.items():
                if dynamics:
                    fresh(name, setting, dynamics, seed, sources, random_returns[dynamics])
        for name in sources_measured:  # the re-use column last
            fresh(name, "same env", "", seed, sources, random_returns[""])

    def ref(setting: str, seed: int) -> tuple[float, float]:
        """(reference return, random return) of a setting: the shipped expert unchanged, true-reward TRPO changed."""
        if setting == "same env":
            return meta["expert_return_mean"], meta["random_return_mean"]
        row = next(r for r in rows if r["kind"] == "true" and r["setting"] == setting and r["seed"] == seed)
        return row["summary"]["final_eval_return"], row["random_return"]

    def score(row: dict) -> float:
        return normalized_score(row["summary"]["final_eval_return"], *ref(row["setting"], row["seed"]))

    def cell(rows_: list[dict]) -> str:
        if not rows_:
            return "—"
        returns = [r["summary"]["final_eval_return"] for r in rows_]
        return f"{mean_std([score(r) for r in rows_])} ({sum(returns) / len(returns):.0f})"

    header = "| reward the fresh policy trains on | MaxEnt α | " + " | ".join(settings) + " |"
    lines = [header, "|---|---|" + "---|" * len(settings)]
    true_cells = [cell([r for r in rows if r["kind"] == "true" and r["setting"] == s]) for s in settings]
    true_cells[0] = f"1 (the shipped expert, {meta['expert_return_mean']:.0f})" + (
        f"; TRPO {true_cells[0]}" if true_cells[0] != "—" else ""
    )
    lines.append("| true env reward (TRPO) | 0 | " + " | ".join(true_cells) + " |")
    for name in sources_measured:
        for alpha in alphas(name):
            picked = [r for r in rows if r["kind"] == "fresh" and r["source"] == name and r["alpha"] == alpha]
            cells = [cell([r for r in picked if r["setting"] == s]) for s in settings]
            lines.append(f"| {name} (form `{SOURCES[name][2]}`) | {alpha:g} | " + " | ".join(cells) + " |")
    expert = meta["expert_return_mean"]
    refs = ", ".join(
        f"seed {seed}: true-reward TRPO {ref(list(settings)[1], seed)[0]:.0f}, random {ref(list(settings)[1], seed)[1]:.0f}"
        for seed in args.seeds
        if len(settings) > 1
    )
    expert_changed = ", ".join(
        f"seed {r['seed']}: {r['final_eval_return']:.0f} ({score({**r, 'summary': r}):.2f})"
        for r in rows
        if r["kind"] == "expert"
    )
    source_scores = ", ".join(
        f"{r['source']} seed {r['seed']} {normalized_score(final_return(r['summary']), expert, meta['random_return_mean']):.2f}"
        for r in rows
        if r["kind"] == "source"
    )
    table = "\n".join(
        [
            f"### Re-use and transfer of learned rewards: {args.env}, fresh policies {args.retrain_frames} env steps",
            "",
            f"Normalised score of the final deterministic policy on the TRUE reward, mean ± std over seeds {args.seeds} "
            "(mean return in brackets); each learned reward comes from "
            + (
                "a recipe-default IRL run of the same seed "
                if not env_settings["source"]
                else f"an IRL run of the same seed with `{' '.join(env_settings['source'])}` (own final score, "
                f"expert-normalised: {source_scores}) "
            )
            + (
                "(DAC-AIRL: `recipes/dac` with AIRL's state-only discriminator, 3000 env steps, the settings of its "
                "learning check) "
                if "DAC-AIRL g(s)" in sources_measured
                else ""
            )
            + "".join(
                f"({name}: `recipes/{SOURCES[name][0]}` with `{' '.join(source_overrides(name, args.env, env_settings))}`"
                + "".join(
                    f"; seed {r['seed']} reused from the finished run `{r['summary']['reused_from']}`"
                    for r in rows
                    if r["kind"] == "source" and r["source"] == name and "reused_from" in r["summary"]
                )
                + ") "
                for name in sources_measured
                if name in OWN_SETTINGS
            )
            + "and trains a fresh TRPO policy alone (`recipes/reward_transfer`). Same env: 0 = random, 1 = the shipped "
            f"expert ({expert:.0f})."
            + (
                f" Changed env (`dynamics={args.dynamics}`): 0 = random, 1 = TRPO on the true reward of the changed env "
                f"({refs}). The shipped expert's own policy on the changed env: {expert_changed} (return, normalised "
                "the same way)."
                if refs
                else ""
            ),
            "",
            *lines,
            "",
            f"`python benchmarks/reward_transfer.py --env {args.env} --dynamics {args.dynamics} --seeds "
            f"{' '.join(map(str, args.seeds))} --alpha {args.alpha:g} --retrain-frames "
            f"{args.retrain_frames} --sources {' '.join(repr(n) for n in args.sources)}"
            + "".join(f" --source-run {value!r}" for value in args.source_run)
            + (" --same-env-only" if args.same_env_only else "")
            + (" --true-same-env" if args.true_same_env else "")
            + f" --out {args.out}`; {stamp()}.",
        ]
    )
    write_result(f"{args.out}.md", table + "\n", results)
    print(table)  # noqa: T201 - a benchmark script's output


if __name__ == "__main__":
    main()
