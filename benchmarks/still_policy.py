"""What a motionless policy scores on each env of the suite: the floor to read an expert-normalised score against.

    python benchmarks/still_policy.py
    python benchmarks/still_policy.py --envs Reacher-v5 --episodes 20

The expert-normalised score puts the uniformly random policy at 0 and the shipped expert at 1. Where the random
policy pays a large control cost (Reacher-v5's -||a||² per step), a policy that never moves is far above 0 without
imitating anything. This runs the all-zeros action (continuous actions only) for ``--episodes`` episodes seeded
0, 1, ... on the env's own reward and normalises the mean return with the shipped expert's ``metadata.json`` (its
expert and random returns, as every recipe scores). Writes ``benchmarks/results/still_policy_raw.json`` and
``still_policy.md`` (under ``--root``).
"""

from __future__ import annotations

import argparse
import json

import numpy as np
from _common import add_root_argument, atomic_write, bench_command, provenance, results_root, uptime, write_result
from suite import SUITE_ENVS

from torchrl_irl.data import available_experts, load_metadata
from torchrl_irl.physics import DM_CONTROL_PREFIX

ENVS = [env for env in SUITE_ENVS if env != "CartPole-v1"]  # the suite's envs with continuous actions


def still_returns(env_id: str, episodes: int) -> list[float]:
    """Returns of the all-zeros action over ``episodes`` episodes seeded 0, 1, ...; the env's reward."""
    if env_id.startswith(DM_CONTROL_PREFIX):
        from dm_control import suite

        domain, task = env_id[len(DM_CONTROL_PREFIX) :].split("-", 1)
        out = []
        for seed in range(episodes):
            env = suite.load(domain, task, task_kwargs={"random": seed})
            spec, step, total = env.action_spec(), env.reset(), 0.0
            while not step.last():
                step = env.step(np.zeros(spec.shape, dtype=spec.dtype))
                total += float(step.reward or 0.0)
            out.append(total)
        return out
    import gymnasium as gym

    env, out = gym.make(env_id), []
    for seed in range(episodes):
        env.reset(seed=seed)
        total, done = 0.0, False
        while not done:
            _, reward, terminated, truncated, _ = env.step(np.zeros(env.action_space.shape, env.action_space.dtype))
            total += float(reward)
            done = terminated or truncated
        out.append(total)
    env.close()
    return out


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--envs", nargs="+", default=list(ENVS))
    parser.add_argument("--episodes", type=int, default=20)
    add_root_argument(parser)
    args = parser.parse_args(argv)
    load, shipped = uptime(), set(available_experts())
    rows = []
    for env_id in args.envs:
        if env_id not in shipped:
            rows.append({"env": env_id, "note": "no shipped expert yet"})
            continue
        meta = load_metadata(env_id)
        returns = still_returns(env_id, args.episodes)
        mean = float(np.mean(returns))
        score = (mean - meta["random_return_mean"]) / (meta["expert_return_mean"] - meta["random_return_mean"])
        rows.append(
            {"env": env_id, "episodes": len(returns), "return_mean": mean, "return_std": float(np.std(returns)),
             "expert_return_mean": meta["expert_return_mean"], "random_return_mean": meta["random_return_mean"],
             "normalized_score": score}
        )  # fmt: skip
    raw = {**provenance(bench_command("still_policy.py")), "uptime": load, "rows": rows}
    root = results_root(args.root)
    atomic_write(root / "still_policy_raw.json", json.dumps(raw, indent=2) + "\n")
    lines = [
        "### A motionless policy's expert-normalised score (the all-zeros action)",
        "",
        "| env | still policy's return | random | shipped expert | still policy's normalised score |",
        "|---|---|---|---|---|",
    ]
    for r in rows:
        if "note" in r:
            lines.append(f"| {r['env']} | {r['note']} | | | |")
            continue
        lines.append(
            f"| {r['env']} | {r['return_mean']:.1f} ± {r['return_std']:.1f} (n={r['episodes']}) "
            f"| {r['random_return_mean']:.1f} | {r['expert_return_mean']:.1f} | **{r['normalized_score']:.2f}** |"
        )
    lines += ["", f"Command: `{raw['command']}`; commit `{raw['commit']}`, machine: {raw['machine']}.", ""]
    write_result("still_policy.md", "\n".join(lines), root)


if __name__ == "__main__":
    main()
