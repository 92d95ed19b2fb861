"""BC benchmark: expert-normalised score vs number of demonstrations (the GAIL paper's 4, 11, 25), 3 seeds.

    python benchmarks/bc.py                         # HalfCheetah-v5 and Hopper-v5 (those shipped)
    python benchmarks/bc.py --envs HalfCheetah-v5 --seeds 0 1 2 --demos 4 11 25

Prints a markdown table and writes it to benchmarks/results/bc.md with the commit and machine.
"""

from __future__ import annotations

import argparse
import json
import logging
import tempfile
import time

from _common import load_recipe, mean_std, stamp, write_result

from torchrl_irl.data import available_experts


def main() -> None:
    p = argparse.ArgumentParser()
    p.add_argument("--envs", nargs="+", default=["HalfCheetah-v5", "Hopper-v5"])
    p.add_argument("--demos", nargs="+", type=int, default=[4, 11, 25])
    p.add_argument("--seeds", nargs="+", type=int, default=[0, 1, 2])
    p.add_argument("--num-steps", type=int, default=10000)
    p.add_argument("--name", default="bc", help="results file stem: benchmarks/results/<name>.md/_raw.json")
    args = p.parse_args()
    bc = load_recipe("bc")
    rows, raw = [], []
    t0 = time.perf_counter()
    shipped = available_experts()
    for env in args.envs:
        if env not in shipped:
            logging.warning("skipping %s: no shipped expert", env)
            continue
        for n in args.demos:
            scores, returns = [], []
            for seed in args.seeds:
                with tempfile.TemporaryDirectory() as tmp:
                    s = bc.main(
                        [
                            f"env={env}",
                            f"num_demos={n}",
                            f"seed={seed}",
                            f"num_steps={args.num_steps}",
                            f"log_dir={tmp}",
                            "eval_interval=1000000",
                            "num_threads=1",
                        ]
                    )
                scores.append(s["normalized_score"])
                returns.append(s["final_return_mean"])
                raw.append(s)
            rows.append(
                f"| {env} | {n} | {args.num_steps} | {mean_std(scores)} | {mean_std(returns)} | {len(args.seeds)} |"
            )
    table = "\n".join(
        [
            "| env | demos | gradient steps | expert-normalised score | return | seeds |",
            "|---|---|---|---|---|---|",
            *rows,
        ]
    )
    text = (
        f"### Behavioural cloning ({args.num_steps} gradient steps, 20% of episodes held out for validation)\n\n"
        f"{table}\n\n{stamp()}; total wall time {time.perf_counter() - t0:.0f} s.\n"
        f"Command: `python benchmarks/bc.py --envs {' '.join(args.envs)} --demos {' '.join(map(str, args.demos))} "
        f"--seeds {' '.join(map(str, args.seeds))} --num-steps {args.num_steps}"
        + (f" --name {args.name}" if args.name != "bc" else "")
        + "`\n"
    )
    print(text)  # noqa: T201 - benchmarks report on stdout
    write_result(f"{args.name}.md", text)
    write_result(f"{args.name}_raw.json", json.dumps(raw, indent=1, default=float))


if __name__ == "__main__":
    logging.basicConfig(level=logging.WARNING)
    main()
