from __future__ import annotations

import shutil
from pathlib import Path

import pytest

from tests.recipes._adversarial import TINY
from tests.recipes.conftest import load_recipe

GAIL_TINY = [*TINY, "discriminator_hidden_sizes=[16,16]"]


@pytest.fixture()
def recipe_module():
    return load_recipe


@pytest.fixture(scope="session")
def _gail_runs(tmp_path_factory):
    """Tiny GAIL runs made once: 256 frames (one checkpoint) and 512 frames (checkpoints at 256 and 512)."""
    base = tmp_path_factory.mktemp("gail_runs")
    mod = load_recipe("gail")
    out = {}
    for frames in (256, 512):
        log_dir = base / str(frames)
        mod.main([*GAIL_TINY, f"total_frames={frames}", f"log_dir={log_dir}"])
        out[frames] = log_dir
    return out


@pytest.fixture()
def gail_run(_gail_runs):
    """``gail_run(tmp_path, frames=512) -> (log_dir, args)``: a private copy of a tiny GAIL run."""

    def make(tmp_path: Path, frames: int = 512) -> tuple[Path, list[str]]:
        log_dir = tmp_path / "runs"
        shutil.copytree(_gail_runs[frames], log_dir)
        return log_dir, [*GAIL_TINY, f"log_dir={log_dir}"]

    return make
