"""Where experts live, without torch: the roots the loaders read (the user's, then the shipped), an env id's
folder, and the demo count its metadata records.

:mod:`torchrl_irl.data.experts` loads and exports experts (and imports torch); the fast pre-check
(:mod:`torchrl_irl.config.env_defaults`) derives defaults before torch loads and reads only what is here.
"""

from __future__ import annotations

import json
import os
import sys
from pathlib import Path

__all__ = [
    "assets_dir",
    "expert_dir",
    "expert_roots",
    "metadata_demo_episodes",
    "package_dir",
    "same_path",
    "shipped_assets_dir",
]

METADATA_FILE = "metadata.json"  # torchrl_irl.data.keys.METADATA_FILE (that package imports torch)
#: where a wheel installs ``assets/experts`` inside the package (setup.py's package_dir)
INSTALLED_EXPERTS = "_experts"
#: an expert's metadata is a few kB; a larger file is not read here (the loaders verify it and say why)
MAX_METADATA_BYTES = 1 << 20


def _user_data_dir() -> Path:
    """The platform's per-user data directory (what ``platformdirs.user_data_dir`` gives, without the dependency)."""
    if sys.platform == "win32":
        base = os.environ.get("LOCALAPPDATA") or str(Path.home() / "AppData" / "Local")
        return Path(base)
    if sys.platform == "darwin":
        return Path.home() / "Library" / "Application Support"
    return Path(os.environ.get("XDG_DATA_HOME") or Path.home() / ".local" / "share")


def assets_dir() -> Path:
    """The user's experts: ``$TORCHRL_IRL_ASSETS``, else ``<user data dir>/torchrl_irl/experts``.

    The expert recipe exports here by default, and the loaders read it before :func:`shipped_assets_dir`. It need
    not exist. On Linux the user data dir is ``$XDG_DATA_HOME`` (default ``~/.local/share``).
    """
    env = os.environ.get("TORCHRL_IRL_ASSETS")
    if env:
        return Path(env).expanduser()
    return _user_data_dir() / "torchrl_irl" / "experts"


def package_dir() -> Path:
    """The installed ``torchrl_irl`` package's folder."""
    return Path(__file__).resolve().parent


def shipped_assets_dir() -> Path:
    """The experts shipped with the package: ``torchrl_irl/_experts`` when installed from the wheel, the
    repository's ``assets/experts`` in a source checkout (an editable install or ``PYTHONPATH``)."""
    package = package_dir()
    installed = package / INSTALLED_EXPERTS
    return installed if installed.is_dir() else package.parent / "assets" / "experts"


def same_path(a: Path, b: Path) -> bool:
    """Whether two paths name the same folder once resolved (``False`` where either cannot be resolved)."""
    try:
        return a.resolve() == b.resolve()
    except OSError:
        return False


def expert_roots(root: str | os.PathLike | None = None) -> list[Path]:
    """The roots the loaders read, in order: ``[root]`` when given (``None`` or ``""``: not given), else
    ``[assets_dir(), shipped_assets_dir()]``."""
    if root is not None and str(root) != "":
        return [Path(root)]
    user, shipped = assets_dir(), shipped_assets_dir()
    return [user] if same_path(user, shipped) else [user, shipped]


def expert_dir(env_id: str, root: str | os.PathLike | None = None) -> Path:
    """The folder of the expert for ``env_id``: under ``root`` when given, else under the first of
    :func:`expert_roots` that holds one (the user's, then the shipped); where none does, the user's (where the
    expert recipe would export it)."""
    name = env_id.replace("/", "_")
    roots = expert_roots(root)
    for base in roots:
        if (base / name / METADATA_FILE).exists():
            return base / name
    return roots[0] / name


def metadata_demo_episodes(env_id: str, root: str | os.PathLike | None = None) -> int | None:
    """The number of demonstration episodes the expert for ``env_id`` records (``demo_episodes`` of its
    metadata), or ``None`` where there is no expert, or its metadata is unreadable or says nothing usable (the
    loaders then refuse it with the reason; a default derived from this count never hides that)."""
    path = expert_dir(env_id, root) / METADATA_FILE
    try:
        if not path.is_file() or path.stat().st_size > MAX_METADATA_BYTES:
            return None
        count = json.loads(path.read_text()).get("demo_episodes")
    except (OSError, ValueError, AttributeError):
        return None
    return count if isinstance(count, int) and not isinstance(count, bool) and count > 0 else None
