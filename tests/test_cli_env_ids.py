"""The recipes' preflight knows the library's own env ids (the DAgger recipe takes env=PointMassNav-v0)."""

from __future__ import annotations

import pytest

from torchrl_irl.cli import OWN_ENV_IDS, check_env_id
from torchrl_irl.conditional.env import POINT_MASS_ENV_ID
from torchrl_irl.config import ConfigError


def test_own_env_ids_match_the_library_envs():
    assert OWN_ENV_IDS == (POINT_MASS_ENV_ID,)


def test_preflight_accepts_own_gymnasium_and_dm_control_ids_and_refuses_others():
    for env_id in (POINT_MASS_ENV_ID, "Pendulum-v1", "dm_control/cheetah-run"):
        check_env_id(env_id)
    with pytest.raises(ConfigError, match="gymnasium does not know this id"):
        check_env_id("PointMassNav-v9")


def test_a_dm_control_run_logs_its_info_lines(tmp_path):
    """Importing dm-control logs through the root logger before the recipe configures logging; the recipe's INFO
    lines (derived defaults, evaluations) must still reach stderr, once each, without absl's INFO chatter."""
    import os
    import subprocess
    import sys
    from pathlib import Path

    root = Path(__file__).resolve().parents[1]
    env = {**os.environ, "PYTHONPATH": str(root), "TORCHRL_IRL_ASSETS": str(tmp_path / "none")}
    proc = subprocess.run(
        [sys.executable, str(root / "recipes/gail/train.py"), "env=dm_control/walker-walk", f"log_dir={tmp_path}"],
        capture_output=True, text=True, env=env, timeout=300, cwd=tmp_path,
    )  # fmt: skip
    assert proc.returncode == 2, proc.stderr  # no expert for walker-walk: refused after the config is loaded
    err = proc.stderr
    assert err.count("env default: gamma=0.99: effective horizon") == 1, err
    assert "env profile: dm_control/walker-walk" in err and "absl INFO" not in err, err
    assert not any(tmp_path.glob("gail_*")), "the failed start left its run directory"
