"""A checkpoint's replay is stored in proportion to the transitions collected, not the buffer's capacity
(``benchmarks/replay_checkpoint_size.py``, both formats measured side by side)."""

from __future__ import annotations

import pytest


def test_replay_bytes_grow_with_the_transitions_not_the_capacity(tmp_path, load_benchmark):
    bench = load_benchmark("replay_checkpoint_size")
    small = bench.main(["--transitions", "500", "--capacity", "20000", "--root", str(tmp_path / "a")])
    large = bench.main(["--transitions", "2000", "--capacity", "20000", "--root", str(tmp_path / "b")])
    roomy = bench.main(["--transitions", "500", "--capacity", "80000", "--root", str(tmp_path / "c")])
    per_row = [r["filled_rows"]["bytes"] / r["rows"] for r in (small, large)]
    assert per_row[1] == pytest.approx(per_row[0], rel=0.05)  # bytes per stored row: constant
    assert large["filled_rows"]["bytes"] > 3.5 * small["filled_rows"]["bytes"]
    assert roomy["filled_rows"]["bytes"] == pytest.approx(small["filled_rows"]["bytes"], rel=0.01)  # capacity x4
    assert roomy["torchrl_dump"]["bytes"] > 3.5 * small["torchrl_dump"]["bytes"]  # TorchRL's dump: the capacity
    assert (tmp_path / "a" / "replay_checkpoint_size_raw.json").exists()
