"""Files the library reads back: per-file sizes and SHA-256 hashes, pickle-free TensorDict loading, named JSON errors.

Every directory the library writes and later trusts (a demonstration set, each checkpoint component) carries
an ``integrity.json`` listing each of its files with its size and SHA-256 digest. Loading checks that list
first: a missing, extra, resized or altered file stops the load with an :class:`IntegrityError` naming the
file and the fix, before a single byte of it is interpreted. TensorDict memmaps are then opened with
``allow_pickle=False`` so that a pickled non-tensor leaf is refused rather than executed, whatever the
manifest says (the hashes detect corruption; refusing pickle is what keeps planted code from running).

Example:
    >>> import tempfile, torch
    >>> from pathlib import Path
    >>> from tensordict import TensorDict
    >>> from torchrl_irl.integrity import load_memmap_safe, verify_manifest, write_manifest
    >>> d = Path(tempfile.mkdtemp())
    >>> _ = TensorDict({"x": torch.arange(3)}, batch_size=[3]).memmap_(d / "data")
    >>> _ = write_manifest(d)
    >>> verify_manifest(d, fix="re-save it")
    >>> load_memmap_safe(d / "data")["x"].tolist()
    [0, 1, 2]
"""

from __future__ import annotations

import hashlib
import json
import os
import pickletools
import shutil
import tempfile
from collections.abc import Iterable
from pathlib import Path
from typing import Any

import torch
from tensordict import TensorDict

__all__ = [
    "MANIFEST_FILE",
    "IntegrityError",
    "file_sha256",
    "is_plain_data_pickle",
    "load_memmap_safe",
    "open_memmap_safe",
    "replace_directory",
    "read_json",
    "verify_manifest",
    "write_manifest",
]

MANIFEST_FILE = "integrity.json"
_FORMAT = "torchrl_irl.integrity"
_CHUNK = 1 << 20


class IntegrityError(ValueError):
    """A file the library wrote no longer holds what it wrote (truncated, altered, missing, planted, garbage)."""


def read_json(path: str | os.PathLike, *, what: str = "JSON file", fix: str = "") -> Any:
    """``json.load`` of ``path`` with an error naming the file when it is not UTF-8 JSON."""
    path = Path(path)
    try:
        return json.loads(path.read_bytes().decode("utf-8"))
    except (UnicodeDecodeError, json.JSONDecodeError) as err:
        raise IntegrityError(f"{what} {path} is not valid JSON ({type(err).__name__}: {err}). {fix}".rstrip()) from err


def file_sha256(path: str | os.PathLike) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as f:
        while chunk := f.read(_CHUNK):
            h.update(chunk)
    return h.hexdigest()


def _files(root: Path, ignore: Iterable[str] = ()) -> list[str]:
    skip = set(ignore)
    return sorted(
        p.relative_to(root).as_posix()
        for p in root.rglob("*")
        if p.is_file() and p.name != MANIFEST_FILE and p.relative_to(root).parts[0] not in skip
    )


def write_manifest(root: str | os.PathLike, *, ignore: Iterable[str] = ()) -> Path:
    """Write ``root/integrity.json``: size and SHA-256 of every file below ``root`` (atomically).

    ``ignore``: top-level names below ``root`` left out (a sub-directory with its own manifest).
    """
    root = Path(root)
    names = _files(root, ignore)
    entries = {name: {"size": (root / name).stat().st_size, "sha256": file_sha256(root / name)} for name in names}
    text = json.dumps({"format": _FORMAT, "version": 1, "files": entries}, indent=1, sort_keys=True) + "\n"
    fd, tmp = tempfile.mkstemp(dir=root, prefix=f".{MANIFEST_FILE}.")
    with os.fdopen(fd, "w") as f:
        f.write(text)
    os.replace(tmp, root / MANIFEST_FILE)
    return root / MANIFEST_FILE


def verify_manifest(root: str | os.PathLike, *, fix: str, ignore: Iterable[str] = ()) -> None:
    """Check every file below ``root`` against ``root/integrity.json``.

    Args:
        root: the directory written together with its manifest.

    Keyword Args:
        fix: what the user should do when the check fails (ends every error message).
        ignore: top-level names below ``root`` not checked here (a sub-directory with its own manifest).

    Raises:
        IntegrityError: the manifest is missing or garbage; a listed file is missing, has another size or
            another hash; a file that the manifest does not list is present (nothing unlisted is read).
    """
    root = Path(root)
    path = root / MANIFEST_FILE
    if not path.is_file():
        raise IntegrityError(f"{root}: no {MANIFEST_FILE} (sizes and hashes of its files) to check it against. {fix}")
    manifest = read_json(path, what="integrity manifest", fix=fix)
    entries = manifest.get("files") if isinstance(manifest, dict) else None
    if (
        not isinstance(entries, dict)
        or manifest.get("format") != _FORMAT
        or not all(isinstance(e, dict) for e in entries.values())
    ):
        raise IntegrityError(f"integrity manifest {path}: expected format {_FORMAT!r} with a 'files' table. {fix}")
    extra = sorted(set(_files(root, ignore)) - set(entries))
    if extra:
        raise IntegrityError(
            f"{root}: file(s) {extra} are not in {MANIFEST_FILE} (not written by this library; planted or left "
            f"over). Nothing was loaded. {fix}"
        )
    for name, entry in sorted(entries.items()):
        f = root / name
        if not f.is_file():
            raise IntegrityError(f"{f}: listed in {MANIFEST_FILE} but missing. {fix}")
        size = f.stat().st_size
        if size != entry.get("size"):
            raise IntegrityError(
                f"{f}: expected {entry.get('size')} bytes, found {size} (truncated or extended). {fix}"
            )
        if file_sha256(f) != entry.get("sha256"):
            raise IntegrityError(f"{f}: SHA-256 differs from {MANIFEST_FILE} (the bytes were altered). {fix}")


# Opcodes that only build plain containers and scalars: no import (GLOBAL, STACK_GLOBAL, EXT*), no call
# (REDUCE, BUILD, INST, OBJ, NEWOBJ*), no persistent ids. A pickle made of these alone cannot run code.
_PLAIN_OPCODES = frozenset(
    "PROTO FRAME STOP MARK POP POP_MARK DUP MEMOIZE PUT BINPUT LONG_BINPUT GET BINGET LONG_BINGET "
    "EMPTY_DICT EMPTY_LIST EMPTY_TUPLE EMPTY_SET TUPLE TUPLE1 TUPLE2 TUPLE3 LIST DICT APPEND APPENDS SETITEM "
    "SETITEMS ADDITEMS FROZENSET NONE NEWTRUE NEWFALSE INT BININT BININT1 BININT2 LONG LONG1 LONG4 FLOAT "
    "BINFLOAT STRING BINSTRING SHORT_BINSTRING UNICODE BINUNICODE SHORT_BINUNICODE BINUNICODE8 BINBYTES "
    "SHORT_BINBYTES BINBYTES8 BYTEARRAY8".split()
)


def is_plain_data_pickle(path: str | os.PathLike) -> bool:
    """Whether a pickle file holds only plain data (dicts, lists, tuples, numbers, strings, bytes, None).

    Checked opcode by opcode without unpickling (``pickletools.genops``): any opcode that imports a name or
    calls an object makes it not plain. TorchRL's replay buffer writes such a file (``prefetch.pkl``) in every
    dump; this is what lets a checkpoint keep it while refusing a planted payload.
    """
    try:
        with open(path, "rb") as f:
            return all(op.name in _PLAIN_OPCODES for op, _, _ in pickletools.genops(f))
    except (ValueError, EOFError, OSError):
        return False


def open_memmap_safe(path: str | os.PathLike, *, fix: str = "") -> TensorDict:
    """Open a TensorDict memmap directory in place, read-only, refusing pickled leaves and files of the wrong size.

    A leaf whose ``meta.json`` shape exceeds its file is an error, never a zero-filled extension of the file; the
    leaves stay the mapped files (nothing is copied): :func:`load_memmap_safe` is this plus a copy into RAM.

    Raises:
        IntegrityError: a pickled or non-tensor leaf, unreadable metadata, or a leaf inconsistent with its file.
    """
    path = Path(path)
    for meta in sorted(path.rglob("meta.json")):
        read_json(meta, what="TensorDict metadata", fix=fix)
    pickles = sorted(p.relative_to(path).as_posix() for p in path.rglob("*.pickle"))
    if pickles:
        raise IntegrityError(
            f"{path}: refusing pickled content {pickles} (unpickling can run arbitrary code); only tensor leaves "
            f"are accepted. {fix}".rstrip()
        )
    try:
        td = TensorDict.load_memmap(path, allow_pickle=False, mode="r")
    except RuntimeError as err:
        if "pickle" in str(err).lower():
            raise IntegrityError(f"{path}: refusing pickled content ({err}). {fix}".rstrip()) from err
        raise IntegrityError(f"{path}: unreadable TensorDict memmap ({err}). {fix}".rstrip()) from err
    except (ValueError, OSError, TypeError, KeyError) as err:
        raise IntegrityError(f"{path}: unreadable TensorDict memmap ({type(err).__name__}: {err}). {fix}") from err
    for key, value in td.items(include_nested=True, leaves_only=True):
        if not isinstance(value, torch.Tensor):
            raise IntegrityError(f"{path}: leaf {key!r} is a {type(value).__name__}, not a tensor. {fix}".rstrip())
    return td


def load_memmap_safe(path: str | os.PathLike, *, fix: str = "") -> TensorDict:
    """:func:`open_memmap_safe`, copied into RAM (the files stay untouched)."""
    return open_memmap_safe(path, fix=fix).clone()


def replace_directory(stage: str | os.PathLike, path: str | os.PathLike) -> None:
    """Move a fully written ``stage`` directory to ``path``, replacing what is there in one rename.

    An existing ``path`` is renamed aside first and removed only after the new one is in place, so a crash leaves
    either the old or the new directory at ``path``, never a mix.
    """
    stage, path = Path(stage), Path(path)
    if not path.exists():
        os.replace(stage, path)
        return
    old = path.with_name(f".{path.name}.old")
    if old.exists():
        shutil.rmtree(old)
    os.replace(path, old)
    os.replace(stage, path)
    shutil.rmtree(old)
