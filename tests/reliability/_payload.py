"""A planted pickle payload: unpickling it creates ``marker`` (a directory), so a test can prove it never ran."""

from __future__ import annotations

import json
import os
import pickle
from pathlib import Path


class _Payload:
    def __init__(self, marker: Path) -> None:
        self.marker = str(marker)

    def __reduce__(self):
        return (os.makedirs, (self.marker,))


def plant_pickle(memmap_dir: Path, marker: Path, name: str = "evil") -> None:
    """Add a non-tensor leaf ``name`` to the TensorDict memmap at ``memmap_dir`` whose content is a pickle."""
    memmap_dir = Path(memmap_dir)
    leaf = memmap_dir / name
    leaf.mkdir()
    (leaf / "meta.json").write_text(
        json.dumps(
            {"_type": "<class 'tensordict.tensorclass.NonTensorData'>", "_metadata": None, "_is_non_tensor": True}
        )
    )
    (leaf / "other.pickle").write_bytes(pickle.dumps(_Payload(marker)))
    meta_path = memmap_dir / "meta.json"
    meta = json.loads(meta_path.read_text())
    meta[name] = {"type": "NonTensorData"}
    meta_path.write_text(json.dumps(meta))
