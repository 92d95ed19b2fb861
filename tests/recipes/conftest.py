from __future__ import annotations

import importlib.util
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]

#: A run of a few hundred frames of an off-policy recipe (``recipes/dac``, ``recipes/sqil``): tiny networks and
#: replay, a warm-up of 100 frames, an evaluation and a checkpoint every 100 frames. A test adds ``env=``,
#: ``total_frames=`` and ``log_dir=``.
TINY_OFF_POLICY = [
    "frames_per_batch=50",
    "init_random_frames=100",
    "hidden_sizes=[16,16]",
    "batch_size=32",
    "buffer_size=400",
    "utd_ratio=0.5",
    "eval_interval=100",
    "eval_episodes=1",
    "final_eval_episodes=1",
    "checkpoint_interval=100",
    "progress=false",
]
#: ``recipes/dac``'s: two demos, tiny discriminators (GAIL's and AIRL's).
TINY_DAC = [
    "num_demos=2",
    *TINY_OFF_POLICY,
    "discriminator_hidden_sizes=[16]",
    "g_hidden_sizes=[16]",
    "h_hidden_sizes=[16]",
    "discriminator_batch_size=32",
]
#: ``recipes/sqil``'s: one demo.
TINY_SQIL = ["num_demos=1", *TINY_OFF_POLICY]


def load_recipe(name: str):
    """Import ``recipes/<name>/train.py`` as a module (recipes are scripts, not a package)."""
    path = ROOT / "recipes" / name / "train.py"
    spec = importlib.util.spec_from_file_location(f"recipe_{name}", path)
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module
    spec.loader.exec_module(module)
    return module


@pytest.fixture()
def recipe():
    return load_recipe


def tb_event_files(run_dir: Path) -> list[Path]:
    return list(Path(run_dir).rglob("events.out.tfevents*"))


def read_scalars(run_dir: Path) -> dict[str, list[tuple[int, float]]]:
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    out: dict[str, list[tuple[int, float]]] = {}
    for f in tb_event_files(run_dir):
        acc = EventAccumulator(str(f))
        acc.Reload()
        for tag in acc.Tags()["scalars"]:
            out.setdefault(tag, []).extend((e.step, e.value) for e in acc.Scalars(tag))
    return out


def image_tags(run_dir: Path) -> set[str]:
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    tags: set[str] = set()
    for f in tb_event_files(run_dir):
        acc = EventAccumulator(str(f))
        acc.Reload()
        tags.update(acc.Tags()["images"])
    return tags
