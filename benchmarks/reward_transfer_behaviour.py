"""What the fresh policies of benchmarks/reward_transfer.py do on Pendulum-v1: swing up and balance, or spin.

    python benchmarks/reward_transfer_behaviour.py          # after benchmarks/reward_transfer.py (same --out)

For each policy of ``<out>_raw.json`` (its newest checkpoint, in the run directory its command names): 5
deterministic episodes on the env it was trained in, and over their last 100 of 200 steps the mean angular speed
``|θ̇|``, the fraction of steps within 0.3 rad of upright, and the mean of the AIRL state-only reward ``g(s)`` of
the same seed (unnormalised). A policy that spins collects more ``g`` than one hanging still (``g`` grows with
``|θ̇|``) but less than one balancing: a local optimum of ``g``, not its maximum. Writes ``<out>_behaviour.md``.
"""

from __future__ import annotations

import argparse
import json
import math
from pathlib import Path

import torch
from _common import RESULTS, stamp, write_result
from tensordict import TensorDict
from torchrl.checkpoint import Checkpoint
from torchrl.envs.utils import ExplorationType, set_exploration_type

from torchrl_irl.envs import make_env
from torchrl_irl.networks import make_actor
from torchrl_irl.rewards import LearnedReward


def _arg(command: str, key: str, default: str = "") -> str:
    for part in command.split():
        if part.startswith(f"{key}="):
            return part.split("=", 1)[1]
    return default


def behaviour(row: dict, g_source: Path, episodes: int = 5) -> dict[str, float]:
    summary = row["summary"]
    command = summary["command"]
    algo = "trpo" if "recipes/trpo/" in command else "reward_transfer"
    run_dir = Path(_arg(command, "log_dir")) / f"{algo}_{summary['env']}_seed{summary['seed']}"
    env = make_env(summary["env"], dynamics=summary.get("dynamics") or None)
    actor = make_actor(
        env.action_spec_unbatched,
        env.observation_spec["observation"].shape[-1],
        hidden_sizes=(64, 64),
        activation="tanh",
        state_dependent_scale=False,
    )
    newest = sorted((run_dir / "checkpoints").glob("checkpoint-*"))[-1]
    actor.load_state_dict(Checkpoint.read_component(newest, "actor"))
    env.set_seed(12345)
    with set_exploration_type(ExplorationType.DETERMINISTIC), torch.no_grad():
        td = torch.stack([env.rollout(200, actor) for _ in range(episodes)])
    obs = td["next", "observation"][:, 100:]
    theta = torch.atan2(obs[..., 1], obs[..., 0])
    g = LearnedReward.from_run(g_source, form="g", normalize="none")
    g_values = g.compute_reward(td[:, 100:].reshape(-1))
    return {
        "true_return": float(td["next", "reward"].sum(-2).mean()),
        "abs_theta_dot": float(obs[..., 2].abs().mean()),
        "upright_fraction": float((theta.abs() < 0.3).float().mean()),
        "mean_g": float(g_values.mean()),
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", default="reward_transfer")
    args = parser.parse_args()
    raw = json.loads((RESULTS / f"{args.out}_raw.json").read_text())
    rows = raw["rows"]
    sources = {
        r["seed"]: Path(_arg(r["summary"].get("command", ""), "log_dir"))
        / f"airl_{r['summary']['env']}_seed{r['seed']}"
        for r in rows
        if r["kind"] == "source" and r["source"] == "AIRL g(s)"
    }
    lines = [
        "| setting | reward the fresh policy trains on | MaxEnt α | seed | true return | mean \\|θ̇\\| | upright | mean g(s) |",
        "|---|---|---|---|---|---|---|---|",
    ]
    measured = []
    for row in rows:
        if row["kind"] not in ("true", "fresh"):
            continue
        b = behaviour(row, sources[row["seed"]])
        measured.append({**{k: row.get(k) for k in ("kind", "setting", "source", "alpha", "seed")}, **b})
        name = "true env reward (TRPO)" if row["kind"] == "true" else row["source"]
        lines.append(
            f"| {row['setting']} | {name} | {row.get('alpha', 0):g} | {row['seed']} | {b['true_return']:.0f} | "
            f"{b['abs_theta_dot']:.2f} | {b['upright_fraction']:.2f} | {b['mean_g']:.2f} |"
        )
    table = "\n".join(
        [
            "### What the fresh policies do (Pendulum-v1, last 100 of 200 steps, 5 deterministic episodes)",
            "",
            "Upright: fraction of steps within 0.3 rad of the top. Mean g(s): the AIRL state-only reward of the same "
            f"seed, unnormalised, along the policy's own states (hanging still at the bottom: about "
            f"{_bottom_g(sources):.2f}).",
            "",
            *lines,
            "",
            f"`python benchmarks/reward_transfer_behaviour.py --out {args.out}`; {stamp()}.",
        ]
    )
    write_result(f"{args.out}_behaviour.md", table + "\n")
    (RESULTS / f"{args.out}_behaviour_raw.json").write_text(json.dumps({"stamp": stamp(), "rows": measured}, indent=2))
    print(table)  # noqa: T201 - a benchmark script's output


def _bottom_g(sources: dict[int, Path]) -> float:
    """g(s) at the bottom at rest, (cos π, sin π, 0), for the first seed's source."""
    g = LearnedReward.from_run(sources[min(sources)], form="g", normalize="none")
    obs = torch.tensor([[math.cos(math.pi), math.sin(math.pi), 0.0]])
    td = TensorDict({"observation": obs, "next": TensorDict({"reward": torch.zeros(1, 1)}, [1])}, [1])
    return float(g.compute_reward(td))


if __name__ == "__main__":
    main()
