"""The compose page's GAIL example (examples/gail_ppo_loop.py, included in docs/howto/compose.md) runs end to end on a tiny budget."""

from __future__ import annotations

import runpy
from pathlib import Path

import pytest

from torchrl_irl.data import available_experts

EXAMPLE = Path(__file__).resolve().parents[1] / "examples" / "gail_ppo_loop.py"


@pytest.mark.skipif("Pendulum-v1" not in available_experts(), reason="Pendulum-v1 expert not shipped")
def test_gail_ppo_example_runs(monkeypatch, capsys):
    monkeypatch.setenv("GAIL_EXAMPLE_FRAMES", "1024")
    namespace = runpy.run_path(str(EXAMPLE), run_name="__main__")
    lines = [line for line in capsys.readouterr().out.splitlines() if line.startswith("batch ")]
    assert len(lines) == 1, lines  # 1024 frames: one batch
    batch = namespace["batch"]
    assert ("next", "env_reward") in batch.keys(True)  # relabelled: the env reward kept apart
    assert batch["next", "reward"].isfinite().all()
