"""Import a runner of ``benchmarks/`` as a module, with ``benchmarks/`` on ``sys.path`` (its ``_common``)."""

from __future__ import annotations

import importlib.util
import sys
from collections.abc import Callable, Iterator
from pathlib import Path
from types import ModuleType

import pytest

REPO = Path(__file__).resolve().parents[2]


@pytest.fixture(scope="module")
def load_benchmark() -> Iterator[Callable[[str], ModuleType]]:
    """``load_benchmark("suite")`` is ``benchmarks/suite.py``, loaded once per test module."""
    path = str(REPO / "benchmarks")
    sys.path.insert(0, path)
    loaded: dict[str, ModuleType] = {}

    def load(name: str) -> ModuleType:
        if name not in loaded:
            spec = importlib.util.spec_from_file_location(f"bench_{name}", REPO / "benchmarks" / f"{name}.py")
            module = importlib.util.module_from_spec(spec)
            spec.loader.exec_module(module)
            loaded[name] = module
        return loaded[name]

    try:
        yield load
    finally:
        sys.path.remove(path)
