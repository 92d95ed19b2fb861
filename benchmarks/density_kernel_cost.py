"""CPU seconds of the density reward's kernel sums per batch: the cost behind benchmarks/density.py's HalfCheetah
settings (``subsample_every``, ``chunk_size``).

    python benchmarks/density_kernel_cost.py

One 2048-row batch of 23-d queries (HalfCheetah's 17 observations + 6 actions) against N demo points (25 000: the
25 shipped HalfCheetah demo episodes; 5000: every 5th of their transitions), bandwidth 0.05 (what the held-out
search chose there), for each chunk size; the log-densities of every chunk size are compared with the default's
(max |difference|). One torch thread, ``time.process_time`` over 3 repeats after one warm-up. Writes
``benchmarks/results/density_kernel_cost_raw.json`` and ``density_kernel_cost.md``.
"""

from __future__ import annotations

import json
import sys
import time

import torch
from _common import RESULTS, load_average, stamp, uptime, write_result

from torchrl_irl.rewards.density import gaussian_kde_log_density

ROWS, DIM, BANDWIDTH, REPEATS = 2048, 23, 0.05, 3


def main() -> None:
    torch.set_num_threads(1)
    g = torch.Generator().manual_seed(0)
    queries = torch.randn(ROWS, DIM, generator=g)
    load = uptime()
    rows = []
    for n in (25_000, 5_000):
        points = torch.randn(n, DIM, generator=g)
        ref = gaussian_kde_log_density(queries, points, BANDWIDTH, chunk_size=4096)
        for chunk in (4096, 512, 128):
            gaussian_kde_log_density(queries, points, BANDWIDTH, chunk_size=chunk)  # warm-up
            c = time.process_time()
            for _ in range(REPEATS):
                out = gaussian_kde_log_density(queries, points, BANDWIDTH, chunk_size=chunk)
            cpu = (time.process_time() - c) / REPEATS
            diff = float((out - ref).abs().max())
            rows.append({"points": n, "chunk_size": chunk, "cpu_s_per_batch": cpu, "max_abs_diff_vs_4096": diff})
            print(rows[-1], flush=True)  # noqa: T201
    raw = {"stamp": stamp(), "uptime": load, "rows": rows, "command": "python benchmarks/density_kernel_cost.py"}
    lines = [
        "### Density reward: CPU seconds of the kernel sums per 2048-row batch (23-d, bandwidth 0.05, one thread)",
        "",
        "| demo points N | chunk_size | CPU s per batch | max \\|Δ log p\\| vs chunk 4096 |",
        "|---|---|---|---|",
        *[
            f"| {r['points']} | {r['chunk_size']} | {r['cpu_s_per_batch']:.3f} | {r['max_abs_diff_vs_4096']:.1e} |"
            for r in rows
        ],
        "",
        f"Load (`uptime`) before: {load_average(load)}. {raw['stamp']}.",
        f"Command: `{raw['command']}`",
        "",
    ]
    write_result("density_kernel_cost_raw.json", json.dumps(raw, indent=2) + "\n", RESULTS)
    text = "\n".join(lines)
    print(text)  # noqa: T201
    write_result("density_kernel_cost.md", text, RESULTS)


if __name__ == "__main__":
    sys.exit(main())
