"""What the integrity checks cost at load time, on the biggest shipped demonstration set.

    python benchmarks/integrity_cost.py            # writes benchmarks/results/integrity_cost_raw.json + .md

Times ``load_demos`` (manifest check + pickle-free read-only memmap load + structural validation) against the
same load without the SHA-256 check, and the SHA-256 pass alone, median of ``--repeats`` runs each (warm page
cache: the files were read once before timing).
"""

from __future__ import annotations

import argparse
import json
import logging
import statistics
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from benchmarks._common import RESULTS, commit, machine, write_result  # noqa: E402
from torchrl_irl.data import load_demos, shipped_assets_dir  # noqa: E402
from torchrl_irl.data.validate import validate_demos  # noqa: E402
from torchrl_irl.integrity import load_memmap_safe, verify_manifest  # noqa: E402

logger = logging.getLogger("integrity_cost")


def _median_s(fn, repeats: int) -> float:
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return statistics.median(times)


def main(argv: list[str] | None = None) -> dict:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=21)
    args = parser.parse_args(argv)
    sets = sorted(
        shipped_assets_dir().glob("*/demos"), key=lambda p: sum(f.stat().st_size for f in p.rglob("*") if f.is_file())
    )
    biggest = sets[-1]
    size = sum(f.stat().st_size for f in biggest.rglob("*") if f.is_file())
    load_demos(biggest)  # warm the page cache
    full = _median_s(lambda: load_demos(biggest), args.repeats)
    unhashed = _median_s(lambda: validate_demos(load_memmap_safe(biggest / "data"), source=str(biggest)), args.repeats)
    hashing = _median_s(lambda: verify_manifest(biggest, fix=""), args.repeats)
    out = {
        "set": str(biggest.relative_to(shipped_assets_dir().parent.parent)),
        "bytes": size,
        "repeats": args.repeats,
        "load_demos_s": full,
        "load_without_hash_check_s": unhashed,
        "sha256_check_s": hashing,
        "sha256_mb_per_s": size / hashing / 1e6,
        "commit": commit(),
        "machine": machine(),
    }
    RESULTS.mkdir(parents=True, exist_ok=True)
    (RESULTS / "integrity_cost_raw.json").write_text(json.dumps(out, indent=2) + "\n")
    md = (
        f"| demo set | size | `load_demos` | without the hash check | SHA-256 check alone |\n|---|---|---|---|---|\n"
        f"| {out['set']} | {size / 1e6:.1f} MB | {full * 1e3:.1f} ms | {unhashed * 1e3:.1f} ms | "
        f"{hashing * 1e3:.1f} ms ({out['sha256_mb_per_s']:.0f} MB/s) |\n\n"
        f"Median of {args.repeats} warm-cache loads; commit `{out['commit']}`, machine: {out['machine']}. "
        "`python benchmarks/integrity_cost.py`\n"
    )
    write_result("integrity_cost.md", md)
    logger.info("%s", md)
    return out


if __name__ == "__main__":
    logging.basicConfig(level=logging.INFO, format="%(message)s")
    main()
