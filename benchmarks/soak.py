"""Soak run: GAIL on HalfCheetah-v5 for 1M env steps; memory, file handles and checkpoint size sampled every 50k.

    nice -n 10 python benchmarks/soak.py                 # ~15-30 min on 2 shared cores
    python benchmarks/soak.py --total-frames 200000      # a shorter check
    python benchmarks/soak.py --render                   # re-render soak.md from soak_raw.json

The recipe runs in a child process (exactly as a user starts it); this script watches it from outside: each time
a checkpoint ``checkpoint-<step>`` appears (``checkpoint_interval`` = the sampling interval) it records the
child's resident memory (``VmRSS``), its open file descriptors (``/proc/<pid>/fd``) and the size of the
checkpoint directory. The raw JSON (``benchmarks/results/soak_raw.json``) is rewritten after every sample, so an
interrupted soak still leaves its partial record. Pass criteria (issue 13): resident memory flat within 5% from
the second sample on (the first holds the one-off warm-up allocations), no growth in open file descriptors (the
peak of the second half of the samples is not above the peak of the first half: a sample can land while a
checkpoint is being written), checkpoint directory bounded (rotation keeps 2).
"""

from __future__ import annotations

import argparse
import json
import logging
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from benchmarks._common import RESULTS, ROOT, commit, machine, write_result  # noqa: E402

logger = logging.getLogger("soak")

RUN = "gail_HalfCheetah-v5_seed0"


def _rss_mb(pid: int) -> float:
    for line in Path(f"/proc/{pid}/status").read_text().splitlines():
        if line.startswith("VmRSS:"):
            return int(line.split()[1]) / 1024
    raise RuntimeError(f"no VmRSS for PID {pid}")


def _open_fds(pid: int) -> int:
    return len(os.listdir(f"/proc/{pid}/fd"))


def _dir_bytes(path: Path) -> int:
    return sum(f.stat().st_size for f in path.rglob("*") if f.is_file()) if path.exists() else 0


def _steps(ckpt_dir: Path) -> list[int]:
    if not ckpt_dir.exists():
        return []
    return sorted(int(p.name.split("-")[1]) for p in ckpt_dir.glob("checkpoint-*") if p.name.split("-")[1].isdigit())


def _verdict(samples: list[dict]) -> dict:
    if len(samples) < 3:
        return {"complete_enough": False}
    base = samples[1]
    rss = [s["rss_mb"] for s in samples[1:]]
    fds = [s["open_fds"] for s in samples[1:]]
    half = len(fds) // 2
    return {
        "complete_enough": True,
        "rss_reference_mb": base["rss_mb"],
        "rss_max_mb": max(rss),
        "rss_max_growth_frac": max(rss) / base["rss_mb"] - 1,
        "rss_flat_within_5pct": max(rss) <= 1.05 * base["rss_mb"],
        "open_fds_min": min(fds),
        "open_fds_max": max(fds),
        # a sample may land while a checkpoint or event file is open: compare the peaks of both halves
        "open_fds_no_growth": max(fds[half:]) <= max(fds[: max(half, 1)]),
        "checkpoint_dir_max_bytes": max(s["checkpoint_dir_bytes"] for s in samples),
        "checkpoints_kept_max": max(s["checkpoints_kept"] for s in samples),
    }


def main(argv: list[str] | None = None) -> dict:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--total-frames", type=int, default=1_000_000)
    parser.add_argument("--interval", type=int, default=50_000)
    parser.add_argument("--out", default=str(RESULTS / "soak_raw.json"))
    parser.add_argument("--render", action="store_true", help="only re-render the table from the raw JSON in --out")
    args = parser.parse_args(argv)
    if args.render:
        record = json.loads(Path(args.out).read_text())
        write_result(Path(args.out).name.replace("_raw.json", ".md"), render(record))
        return record
    overrides = [
        "env=HalfCheetah-v5",
        "num_demos=25",
        "gamma=0.99",
        "max_kl=0.01",
        f"total_frames={args.total_frames}",
        f"checkpoint_interval={args.interval}",
        "eval_interval=100000",
        "eval_episodes=2",
        "final_eval_episodes=2",
        "progress=false",
    ]
    out_path = Path(args.out)
    out_path.parent.mkdir(parents=True, exist_ok=True)
    record: dict = {
        "command": "python recipes/gail/train.py " + " ".join(overrides),
        "total_frames": args.total_frames,
        "interval": args.interval,
        "commit": commit(),
        "machine": machine(),
        "samples": [],
        "finished": False,
    }
    with tempfile.TemporaryDirectory(prefix="soak-") as tmp:
        log_dir = Path(tmp)
        ckpt_dir = log_dir / RUN / "checkpoints"
        cmd = [sys.executable, str(ROOT / "recipes/gail/train.py"), *overrides, f"log_dir={log_dir}"]
        env = {**os.environ, "PYTHONPATH": str(ROOT)}
        t0 = time.perf_counter()
        with open(log_dir / "stderr.txt", "w") as err:
            proc = subprocess.Popen(cmd, cwd=ROOT, env=env, stdout=subprocess.DEVNULL, stderr=err)
            seen: set[int] = set()
            while proc.poll() is None:
                new = [s for s in _steps(ckpt_dir) if s not in seen]
                for step in new:
                    seen.add(step)
                    try:
                        sample = {
                            "env_steps": step,
                            "wall_s": round(time.perf_counter() - t0, 1),
                            "rss_mb": round(_rss_mb(proc.pid), 1),
                            "open_fds": _open_fds(proc.pid),
                            "checkpoint_dir_bytes": _dir_bytes(ckpt_dir),
                            "checkpoints_kept": len(_steps(ckpt_dir)),
                        }
                    except (FileNotFoundError, ProcessLookupError):
                        seen.discard(step)  # a file vanished mid-listing (a rename), or the child exited: retry
                        break
                    record["samples"].append(sample)
                    record["verdict"] = _verdict(record["samples"])
                    out_path.write_text(json.dumps(record, indent=2) + "\n")
                    logger.info("%s", sample)
                time.sleep(0.2)
        record["returncode"] = proc.returncode
        record["finished"] = proc.returncode == 0
        record["wall_s"] = round(time.perf_counter() - t0, 1)
        summary = log_dir / RUN / "summary.json"
        if summary.exists():
            s = json.loads(summary.read_text())
            record["final_eval_return"] = s.get("final_eval_return")
            record["normalized_score"] = s.get("normalized_score")
        if proc.returncode != 0:
            record["stderr_tail"] = (log_dir / "stderr.txt").read_text()[-3000:]
    record["verdict"] = _verdict(record["samples"])
    out_path.write_text(json.dumps(record, indent=2) + "\n")
    if out_path.parent.resolve() == RESULTS.resolve():
        write_result(out_path.name.replace("_raw.json", ".md"), render(record))
    else:
        out_path.with_suffix(".md").write_text(render(record))
    return record


def render(record: dict) -> str:
    v = record.get("verdict", {})
    rows = "\n".join(
        f"| {s['env_steps']:,} | {s['rss_mb']:.0f} | {s['open_fds']} | {s['checkpoint_dir_bytes'] / 1e6:.2f} | "
        f"{s['checkpoints_kept']} |"
        for s in record["samples"]
    )
    status = "finished" if record.get("finished") else "**partial (did not finish)**"
    lines = [
        "| env steps | RSS (MB) | open fds | checkpoint dir (MB) | checkpoints kept |",
        "|---|---|---|---|---|",
        rows,
        "",
        f"Run {status}, {record.get('wall_s', '?')} s.",
    ]
    if v.get("complete_enough"):
        lines.append(
            f"RSS from {v['rss_reference_mb']:.0f} MB (second sample) to at most {v['rss_max_mb']:.0f} MB "
            f"({v['rss_max_growth_frac']:+.1%}; flat within 5%: {v['rss_flat_within_5pct']}); open fds "
            f"{v['open_fds_min']}-{v['open_fds_max']} (no growth: {v['open_fds_no_growth']}); checkpoint dir at most "
            f"{v['checkpoint_dir_max_bytes'] / 1e6:.2f} MB ({v['checkpoints_kept_max']} checkpoints kept)."
        )
    lines.append(f"Measured at commit `{record['commit']}`, machine: {record['machine']}. `{record['command']}`")
    return "\n".join(lines) + "\n"


if __name__ == "__main__":
    logging.basicConfig(level=logging.INFO, format="%(asctime)s %(message)s")
    main()
