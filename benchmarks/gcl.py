"""GCL vs GAIL at equal env steps, with the regularisation ablation of Finn et al. (2016).

    python benchmarks/gcl.py                                   # Pendulum-v1 (+ HalfCheetah-v5, Hopper-v5 if shipped)
    python benchmarks/gcl.py --envs Pendulum-v1 --seeds 0 --total-frames 100000 --jobs 2
    python benchmarks/gcl.py --envs HalfCheetah-v5 --seeds 0 1 2 --total-frames 1000000 --extra num_demos=25

    python benchmarks/gcl.py --compare-samplers                 # PPO vs iLQR sampler, Pendulum + InvertedPendulum
    python benchmarks/gcl.py --compare-samplers --render        # re-render gcl_samplers.md from its raw JSON

For each env and seed, five runs with the same env-step budget and the same policy optimiser settings: GCL
without regulariser, with ``g_lcr``, with ``g_mono``, with both, and GAIL. Reported per run: the expert-normalised
score of the final deterministic policy (0 = random, 1 = expert) and the reward-recovery correlation
(:mod:`torchrl_irl.metrics`) between the learned reward and the env reward on 10 held-out expert episodes (never
trained on) and 10 random episodes: GCL's ``−c_θ(x, u)``, GAIL's ``−log(1 − D(x, u))`` (the reward its policy
optimised). ``--compare-samplers`` instead runs GCL with its two samplers at the same env-step budget
(:func:`compare_samplers`). Each run is a subprocess of the recipe (``--jobs`` at once) and one cell under the
results root (``--root``, else ``$TORCHRL_IRL_BENCH_ROOT``, else ``benchmarks/results``; ``benchmarks/_common.py``):
a rerun of the same command skips the finished cells and resumes a stopped one from its checkpoint. The table goes
to ``<root>/gcl.md`` with the commit and machine, the summaries to ``gcl_raw.json``.
"""

from __future__ import annotations

import argparse
import json
import logging
import subprocess
import sys
import time
from pathlib import Path

import torch
from _common import (
    _START_COMMIT,
    ROOT,
    Cells,
    add_root_argument,
    cell_id,
    commit,
    commit_line,
    load_average,
    machine,
    mean_std,
    results_root,
    stamp,
    uptime,
    write_result,
)

from torchrl_irl.data import available_experts

VARIANTS = {  # name -> (recipe, overrides)
    "GCL": ("gcl", ["lcr_weight=0", "mono_weight=0"]),
    "GCL + lcr": ("gcl", ["lcr_weight={lcr}", "mono_weight=0"]),
    "GCL + mono": ("gcl", ["lcr_weight=0", "mono_weight={mono}"]),
    "GCL + lcr + mono": ("gcl", ["lcr_weight={lcr}", "mono_weight={mono}"]),
    "GAIL": ("gail", []),
}
# Shared by both recipes (same field names): the policy optimiser and the collection.
COMMON = ["policy_optimizer={policy}", "gamma=0.95", "lr=3e-4", "num_envs=8", "frames_per_batch=1600", "progress=false"]
HELDOUT, RANDOM_EPISODES = 10, 10
# --compare-samplers: Algorithm 1's sampler by RL (PPO on −c) vs by trajectory optimisation (iLQR on c)
SAMPLERS = {  # name -> (recipe, overrides); PPO starts from a random policy, iLQR from the BC fit or from zeros
    "PPO": ("gcl", ["policy_optimizer=ppo", *COMMON[1:]]),
    "iLQR": ("gcl_ilqr", ["ilqr_init=bc"]),
    "iLQR, zero init": ("gcl_ilqr", ["ilqr_init=zeros"]),
}
# env -> (env-step budget, overrides for every sampler). InvertedPendulum: the cost compares the first H = 100
# steps of the 1000-step episodes (terminations priced by absorbing steps); iLQR through MuJoCo finite
# differences (10 simulator steps per point and iteration) is sized to the shared CPU: 2 conditions x 10
# rollouts, 3 iLQR iterations per GCL iteration, 3 evaluation episodes of 1000 steps.
IP_ILQR = ["ilqr_conditions=2", "ilqr_samples_per_condition=10", "ilqr_iterations=3"]  # recipes/gcl_ilqr only
SAMPLER_ENVS = {  # env -> (budget, overrides of every sampler, overrides of the iLQR sampler)
    "Pendulum-v1": (40_000, [], []),
    "InvertedPendulum-v5": (20_000, ["horizon=100", "allow_variable_horizon=true", "final_eval_episodes=3"], IP_ILQR),
}


def _gail_reward_correlation(run_dir: Path, env: str, seed: int) -> dict[str, float]:
    """Reward recovery of a finished GAIL run: its discriminator reward on the GCL recipe's held-out data."""
    from torchrl.checkpoint import Checkpoint

    from torchrl_irl.data import load_expert_demos, num_episodes
    from torchrl_irl.envs import NORM_KEY, ObsNormStats, make_env
    from torchrl_irl.metrics import collect_random_transitions, reward_fn_from_module, reward_recovery
    from torchrl_irl.rewards.networks import make_discriminator
    from torchrl_irl.rewards.transform import learned_reward

    ckpt = sorted((run_dir / "checkpoints").glob("checkpoint-*"))[-1]
    obs_norm = ObsNormStats.from_state_dict(Checkpoint.read_component(ckpt, "obs_norm"))
    state = Checkpoint.read_component(ckpt, "discriminator")
    probe = make_env(env)
    obs_dim = probe.observation_spec["observation"].shape[-1]
    disc = make_discriminator(obs_dim, probe.action_spec.shape[-1], observation_key=NORM_KEY)
    disc.load_state_dict({k: torch.as_tensor(v) for k, v in state.items()})
    demos = load_expert_demos(env)
    ids = torch.unique(demos["episode"])[num_episodes(demos) - HELDOUT :]
    heldout = obs_norm.apply(demos[torch.isin(demos["episode"], ids)].clone())
    rnd = obs_norm.apply(collect_random_transitions(env, RANDOM_EPISODES, seed=seed + 30_000))
    fn = reward_fn_from_module(disc, "logits_expert_is_high", transform=lambda logit: learned_reward(logit, "gail"))
    return reward_recovery(fn, {"expert": heldout, "random": rnd})


def _launch(recipe: str, args: list[str], log_dir: Path, where: list[str] | None = None) -> subprocess.Popen:
    """The recipe in a subprocess: in ``log_dir``, or where ``where`` (a cell's ``recipe_args``) puts it."""
    cmd = [sys.executable, str(ROOT / "recipes" / recipe / "train.py"), *args, *(where or [f"log_dir={log_dir}"])]
    logging.info("launch: %s", " ".join(cmd))
    out = open(log_dir / "stdout.log", "a")  # noqa: SIM115 - closed with the process below
    proc = subprocess.Popen(cmd, cwd=ROOT, stdout=out, stderr=subprocess.STDOUT)
    proc.log_file = out  # type: ignore[attr-defined]
    return proc


def _collect(job: tuple, returncode: int, log_dir: Path, started: float) -> dict:
    env, seed, name, recipe, _ = job
    if returncode != 0:
        tail = (log_dir / "stdout.log").read_text()[-3000:]
        raise RuntimeError(f"{name} on {env} (seed {seed}) failed:\n{tail}")
    run_dir = log_dir / Cells.RUN if (log_dir / Cells.RUN).is_dir() else next(log_dir.glob(f"{recipe}_*"))
    if not (run_dir / "summary.json").exists():
        raise SystemExit(f"{name} on {env} (seed {seed}) stopped before its end (checkpointed): rerun the command.")
    summary = json.loads((run_dir / "summary.json").read_text())
    if recipe == "gail":
        summary["reward_correlation"] = _gail_reward_correlation(run_dir, env, seed)
    summary.update(variant=name, run_wall_s=time.perf_counter() - started)
    logging.warning(
        "%s %s seed %d: score %.3f, reward corr %.3f (%.0f s)",
        env,
        name,
        seed,
        summary["normalized_score"],
        summary["reward_correlation"].get("all/pearson", float("nan")),
        summary["run_wall_s"],
    )
    return summary


def render_samplers(raw: dict) -> str:
    """The docs table of the sampler comparison (docs/algorithms/gcl.md), from its raw JSON (``gcl_samplers_raw.json``)."""
    rows = []
    for env in dict.fromkeys(r["env"] for r in raw["runs"]):
        for sampler in SAMPLERS:
            runs = [r for r in raw["runs"] if r["env"] == env and r["variant"] == sampler]
            if not runs:
                continue
            failed = [r for r in runs if "failed" in r]
            runs = [r for r in runs if "failed" not in r]
            if not runs:
                rows.append(f"| {env} | {sampler} | failed: {failed[0]['failed'][:200]} | | | | | | | {len(failed)} |")
                continue
            per_seed = ", ".join(f"{r['seed']}: {r['normalized_score']:.2f}" for r in runs)
            floors = "—"
            ilqr = runs[0].get("sampler") == "ilqr"
            if ilqr:
                floors = (
                    f"BC {mean_std([r.get('bc_policy_score', float('nan')) for r in runs])}; iLQR on the untrained "
                    f"cost {mean_std([r['untrained_cost_planner_score'] for r in runs])}; on the task cost "
                    f"{mean_std([r['true_cost_planner_score'] for r in runs])}"
                )
            model = f"{int(sum(r['model_steps'] for r in runs) / len(runs)):,}" if ilqr else "—"
            rollouts = "—"
            if ilqr:  # the sampler's own rollouts (env reward, never learned on), first and last iteration
                first = mean_std([r["curve"][0]["train/episode_return"] for r in runs])
                last = mean_std([r["curve"][-1]["train/episode_return"] for r in runs])
                rollouts = f"{first} → {last}"
            rows.append(
                f"| {env} | {sampler} | {mean_std([r['normalized_score'] for r in runs])} ({per_seed}) | {floors} "
                f"| {rollouts} | {mean_std([r['reward_correlation']['all/pearson'] for r in runs])} "
                f"| {int(sum(r['env_steps'] for r in runs) / len(runs)):,} | {model} "
                f"| {sum(r['run_wall_s'] for r in runs) / len(runs) / 60:.1f} min | {len(runs)} |"
            )
    table = "\n".join(
        [
            "| env | sampler | expert-normalised score (per seed) | references on the same states (score) | sampler "
            "rollouts' env return, first → last iteration | reward corr. (Pearson) | env steps | model steps | wall per "
            "run | seeds |",
            "|---|---|---|---|---|---|---|---|---|---|",
            *rows,
        ]
    )
    return (
        "### Guided Cost Learning: policy-gradient sampler vs trajectory-optimising sampler (Algorithm 1, line 6)\n\n"
        f"{table}\n\n"
        "Same demos, cost network, cost steps and env-step budget per env. PPO: the recipe's default sampler, score of "
        "its final deterministic policy. iLQR (`recipes/gcl_ilqr`): linear-Gaussian controllers from iLQR on the learned "
        "cost, sampled in the env; the policy scored is the iLQR feedback controller planned on the final learned "
        "cost through the model (analytic Pendulum; MuJoCo finite differences for InvertedPendulum) from each "
        "evaluation state. References, scored on the same evaluation states: the BC policy of the demos (the "
        "source of iLQR's first controls), iLQR from the same start on the untrained cost network and on the task's "
        "own cost (Pendulum's exact cost; InvertedPendulum's smooth surrogate, control/costs.py). Sampler rollouts: "
        "the stochastic linear-Gaussian samples of the first and last iteration, on the env reward (a diagnostic; "
        "the learner never sees it). Model steps: iLQR's line-search and finite-difference "
        "steps through the model (not env samples). Reward corr.: −c(x,u) vs the env reward per transition on held-out "
        "expert + random episodes. Score 0 = random, 1 = expert.\n\n"
        f"{commit_line(raw)}; load (`uptime`) at the start: {load_average(raw['uptime_start'])}, at the end: "
        f"{load_average(raw.get('uptime_end', 'n/a (partial)'))}.\n"
        f"Command: `{raw['command']}`\n"
    )


def compare_samplers(args: argparse.Namespace) -> None:
    """GCL with the PPO sampler vs the iLQR sampler on ``--envs`` (default: Pendulum-v1, InvertedPendulum-v5).

    One run at a time, each a cell under the results root: the raw JSON (every summary, commit, machine, uptime) is
    rewritten after each run, and a rerun of the same command skips the finished cells and resumes a stopped one (a
    failed run is shown as failed and run again next time).
    """
    root = results_root(args.root)
    raw_path = root / "gcl_samplers_raw.json"
    if args.render:
        raw = json.loads(raw_path.read_text())
        write_result("gcl_samplers.md", render_samplers(raw), root)
        return
    envs = [e for e in (args.envs if args.envs_given else list(SAMPLER_ENVS)) if e in available_experts()]
    cmd = (
        f"python benchmarks/gcl.py --compare-samplers --envs {' '.join(envs)} --seeds {' '.join(map(str, args.seeds))}"
    )
    cells = Cells("gcl_samplers", root)
    raw = {"commit": _START_COMMIT, "machine": machine(), "uptime_start": uptime(), "command": cmd, "runs": []}
    for seed, env, name in [(s, e, n) for s in args.seeds for e in envs for n in SAMPLERS]:  # seed 0 first
        budget, extra, ilqr_extra = SAMPLER_ENVS.get(env, (args.total_frames, [], []))
        recipe, overrides = SAMPLERS[name]
        extra = [*extra, *ilqr_extra] if recipe == "gcl_ilqr" else extra
        run_args = [f"env={env}", f"seed={seed}", f"total_frames={budget}", "num_threads=1", "progress=false"]
        run_args += [*overrides, *extra, f"heldout_demos={HELDOUT}", f"random_episodes={RANDOM_EPISODES}"]
        run_args += list(args.extra)
        cell = cell_id(env, name, f"seed{seed}")
        summary = cells.finished(cell)
        if summary is not None:
            cells.skipped.append(cell)
        else:
            attempt = cells.begin(cell, key={"env": env, "seed": seed, "sampler": name})
            log_dir = cells.cell_dir(cell)
            started = time.perf_counter()
            proc = _launch(recipe, run_args, log_dir, cells.recipe_args(cell))
            try:
                proc.wait()
            finally:
                if proc.poll() is None:  # an error or Ctrl-C: the run checkpoints on SIGTERM
                    proc.terminate()
                    proc.wait()
                proc.log_file.close()
                attempt.close()
            try:
                summary = _collect((env, seed, name, recipe, run_args), proc.returncode, log_dir, started)
                summary = attempt.finish({**summary, "overrides": run_args})
            except RuntimeError as err:  # recorded and shown in the table; the other runs go on
                logging.error("%s", err)
                summary = {"env": env, "seed": seed, "variant": name, "failed": str(err)[-1500:], "overrides": run_args}
        raw["runs"].append(summary)
        write_result(raw_path.name, json.dumps(raw, indent=1, default=float), root)
    raw["uptime_end"] = uptime()
    raw["commit_at_end"] = commit()
    write_result(raw_path.name, json.dumps(raw, indent=1, default=float), root)
    text = render_samplers(raw)
    print(text)  # noqa: T201 - benchmarks report on stdout
    write_result("gcl_samplers.md", text, root)


def main() -> None:
    p = argparse.ArgumentParser()
    p.add_argument("--envs", nargs="+", default=["Pendulum-v1", "HalfCheetah-v5", "Hopper-v5"])
    p.add_argument("--seeds", nargs="+", type=int, default=[0])
    p.add_argument("--total-frames", type=int, default=100_000)
    p.add_argument("--variants", nargs="+", default=list(VARIANTS), choices=list(VARIANTS))
    p.add_argument("--lcr-weight", type=float, default=0.1)
    p.add_argument("--mono-weight", type=float, default=0.1)
    p.add_argument("--policy-optimizer", default="ppo", choices=["ppo", "trpo"])
    p.add_argument("--jobs", type=int, default=1, help="runs at once (each uses one thread)")
    p.add_argument("--extra", nargs="*", default=[], help="overrides passed to every run, e.g. num_demos=25")
    p.add_argument("--out", default="gcl.md")
    p.add_argument("--compare-samplers", action="store_true", help="PPO vs iLQR sampler (compare_samplers)")
    p.add_argument("--render", action="store_true", help="with --compare-samplers: re-render the table only")
    add_root_argument(p)
    args = p.parse_args()
    args.envs_given = any(a == "--envs" or a.startswith("--envs=") for a in sys.argv[1:])
    if args.compare_samplers:
        compare_samplers(args)
        return
    shipped = available_experts()
    envs = [e for e in args.envs if e in shipped]
    for e in set(args.envs) - set(envs):
        logging.warning("skipping %s: no shipped expert", e)
    fmt = {"lcr": args.lcr_weight, "mono": args.mono_weight, "policy": args.policy_optimizer}
    jobs = []
    for env in envs:
        for seed in args.seeds:
            for name in args.variants:
                recipe, overrides = VARIANTS[name]
                run_args = [f"env={env}", f"seed={seed}", f"total_frames={args.total_frames}", "num_threads=1"]
                run_args += [o.format(**fmt) for o in COMMON + overrides] + list(args.extra)
                if recipe == "gcl":
                    run_args += [f"heldout_demos={HELDOUT}", f"random_episodes={RANDOM_EPISODES}"]
                jobs.append((env, seed, name, recipe, run_args))

    t0 = time.perf_counter()
    root = results_root(args.root)
    cells = Cells(Path(args.out).stem, root)
    names = [cell_id(name, env, f"seed{seed}") for env, seed, name, _, _ in jobs]
    results: list[dict] = [cells.finished(c) for c in names if cells.finished(c) is not None]
    cells.skipped += [c for c in names if cells.finished(c) is not None]
    pending = [(i, job) for i, job in enumerate(jobs) if cells.finished(names[i]) is None]
    running: list[tuple] = []
    try:
        while pending or running:
            while pending and len(running) < args.jobs:
                i, (env, seed, name, recipe, run_args) = pending.pop(0)
                attempt = cells.begin(names[i], key={"env": env, "seed": seed, "variant": name})
                log_dir = cells.cell_dir(names[i])
                proc = _launch(recipe, run_args, log_dir, cells.recipe_args(names[i]))
                running.append((i, log_dir, proc, time.perf_counter(), attempt))
            time.sleep(2)
            for item in list(running):
                i, log_dir, proc, started, attempt = item
                if proc.poll() is None:
                    continue
                running.remove(item)
                proc.log_file.close()
                results.append(attempt.finish(_collect(jobs[i], proc.returncode, log_dir, started)))
    finally:  # an error or Ctrl-C must not leave orphaned training runs behind (they checkpoint on SIGTERM)
        for _, _, proc, _, attempt in running:
            proc.terminate()
            proc.wait()
            proc.log_file.close()
            attempt.close()

    rows = []
    for env in envs:
        for name in args.variants:
            runs = [r for r in results if r["env"] == env and r["variant"] == name]
            if not runs:
                continue
            corr = [r["reward_correlation"] for r in runs]
            rows.append(
                f"| {env} | {name} | {mean_std([r['normalized_score'] for r in runs])} "
                f"| {mean_std([r['final_eval_return'] for r in runs])} "
                f"| {mean_std([c['all/pearson'] for c in corr])} | {mean_std([c['all/spearman'] for c in corr])} "
                f"| {mean_std([c['episode/spearman'] for c in corr])} "
                f"| {runs[0]['env_steps']} | {len(runs)} |"
            )
    table = "\n".join(
        [
            "| env | method | expert-normalised score | final return | reward corr. (Pearson) | reward corr. "
            "(Spearman) | episode-return corr. (Spearman) | env steps | seeds |",
            "|---|---|---|---|---|---|---|---|---|",
            *rows,
        ]
    )
    cmd = (
        f"python benchmarks/gcl.py --envs {' '.join(envs)} --seeds {' '.join(map(str, args.seeds))} "
        f"--total-frames {args.total_frames} --lcr-weight {args.lcr_weight} --mono-weight {args.mono_weight} "
        f"--policy-optimizer {args.policy_optimizer} --jobs {args.jobs}"
        + (f" --extra {' '.join(args.extra)}" if args.extra else "")
        + (f" --out {args.out}" if args.out != "gcl.md" else "")
    )
    text = (
        f"### Guided Cost Learning vs GAIL ({args.total_frames} env steps each, {args.policy_optimizer.upper()} "
        f"sampler/generator, regulariser weights lcr={args.lcr_weight}, mono={args.mono_weight})\n\n{table}\n\n"
        "Score: final deterministic policy, 10 episodes, 0 = random, 1 = expert. Reward correlation: learned reward "
        f"(GCL −c(x,u), GAIL −log(1−D)) vs the env reward per transition on {HELDOUT} held-out expert and "
        f"{RANDOM_EPISODES} random episodes pooled; episode-return correlation over those {HELDOUT + RANDOM_EPISODES} "
        f"episodes.\n\n{cells.report()}. {stamp()}; wall time of this invocation {time.perf_counter() - t0:.0f} s.\n"
        f"Command: `{cmd}`\n"
    )
    print(text)  # noqa: T201 - benchmarks report on stdout
    write_result(args.out, text, root)
    write_result(Path(args.out).stem + "_raw.json", json.dumps(results, indent=1, default=float), root)


if __name__ == "__main__":
    logging.basicConfig(level=logging.WARNING)
    main()
