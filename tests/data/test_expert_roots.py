"""Where experts are read and written: the user's folder first, then the shipped one; exports never go into the
installed package."""

from __future__ import annotations

import json
import logging
import shutil
from pathlib import Path

import pytest

from torchrl_irl import expert_roots as roots_mod
from torchrl_irl.data import (
    assets_dir,
    available_experts,
    expert_dir,
    expert_roots,
    load_expert_demos,
    load_metadata,
    shipped_assets_dir,
)
from torchrl_irl.data import experts as experts_mod
from torchrl_irl.integrity import write_manifest

PENDULUM = "Pendulum-v1"


def test_user_dir_is_the_env_var_else_the_platform_data_dir(monkeypatch, tmp_path):
    monkeypatch.setenv("TORCHRL_IRL_ASSETS", str(tmp_path / "mine"))
    assert assets_dir() == tmp_path / "mine"
    monkeypatch.delenv("TORCHRL_IRL_ASSETS")
    monkeypatch.setattr(roots_mod.sys, "platform", "linux")
    monkeypatch.setenv("XDG_DATA_HOME", str(tmp_path / "xdg"))
    assert assets_dir() == tmp_path / "xdg" / "torchrl_irl" / "experts"
    monkeypatch.delenv("XDG_DATA_HOME")
    monkeypatch.setenv("HOME", str(tmp_path / "home"))
    assert assets_dir() == tmp_path / "home" / ".local" / "share" / "torchrl_irl" / "experts"
    monkeypatch.setattr(roots_mod.sys, "platform", "darwin")
    assert assets_dir() == tmp_path / "home" / "Library" / "Application Support" / "torchrl_irl" / "experts"


def test_shipped_dir_in_a_checkout_is_assets_experts():
    root = Path(__file__).resolve().parents[2]
    assert shipped_assets_dir() == root / "assets" / "experts"
    assert expert_roots() == [assets_dir(), shipped_assets_dir()]
    assert expert_roots("/x") == [Path("/x")]
    assert expert_roots("") == expert_roots(None)  # a recipe's demo_root= left empty


def _user_copy(env_id: str = PENDULUM) -> Path:
    """The shipped expert copied into the user's folder, with a marker in its metadata (manifest rewritten)."""
    dst = assets_dir() / env_id
    shutil.copytree(shipped_assets_dir() / env_id, dst)
    meta_file = dst / "metadata.json"
    meta = json.loads(meta_file.read_text())
    meta["seed"] = 12345
    meta_file.write_text(json.dumps(meta))
    write_manifest(dst, ignore=("demos",))
    return dst


def test_the_users_expert_is_read_before_the_shipped_one_and_the_log_says_so(monkeypatch, tmp_path, caplog):
    monkeypatch.setenv("TORCHRL_IRL_ASSETS", str(tmp_path / "mine"))
    shipped_seed = load_metadata(PENDULUM)["seed"]
    assert expert_dir(PENDULUM) == shipped_assets_dir() / PENDULUM
    with caplog.at_level(logging.INFO, logger="torchrl_irl.data.experts"):
        load_expert_demos(PENDULUM)
    assert f"the shipped expert at {shipped_assets_dir() / PENDULUM}" in caplog.text
    caplog.clear()
    mine = _user_copy()
    assert expert_dir(PENDULUM) == mine and load_metadata(PENDULUM)["seed"] == 12345 != shipped_seed
    assert PENDULUM in available_experts() and available_experts(tmp_path / "mine") == [PENDULUM]
    with caplog.at_level(logging.INFO, logger="torchrl_irl.data.experts"):
        load_expert_demos(PENDULUM)
    assert f"the user's expert at {mine}, in place of the shipped one at {shipped_assets_dir() / PENDULUM}" in (
        caplog.text
    )
    # an explicit root reads that root only
    assert load_metadata(PENDULUM, shipped_assets_dir())["seed"] == shipped_seed


def test_missing_expert_names_both_roots(monkeypatch, tmp_path):
    monkeypatch.setenv("TORCHRL_IRL_ASSETS", str(tmp_path / "mine"))
    with pytest.raises(FileNotFoundError, match=r"no expert in .*mine and .*assets/experts.*torchrl-irl expert"):
        load_metadata("Pusher-v5")  # an env no expert ships for


def test_export_into_the_installed_package_is_refused(monkeypatch, tmp_path):
    """An installed wheel holds torchrl_irl/_experts: an export_dir inside the package is refused, the default and
    any other folder are accepted."""
    fake_pkg = tmp_path / "site-packages" / "torchrl_irl"
    (fake_pkg / experts_mod.INSTALLED_EXPERTS).mkdir(parents=True)
    monkeypatch.setattr(roots_mod, "__file__", str(fake_pkg / "expert_roots.py"))
    assert shipped_assets_dir() == fake_pkg / experts_mod.INSTALLED_EXPERTS
    with pytest.raises(ValueError, match=r"export_dir=.*_experts: inside the installed package"):
        experts_mod.resolve_export_root(fake_pkg / experts_mod.INSTALLED_EXPERTS)
    assert experts_mod.resolve_export_root() == assets_dir()
    assert experts_mod.resolve_export_root(tmp_path / "elsewhere") == tmp_path / "elsewhere"
