"""collector=lean|torchrl|multisync|ray: one batch contract, weights pushed after each update, Ray on loopback only."""

from __future__ import annotations

import ipaddress
import json
import os
import re
import shutil
import subprocess
import sys
import time
from pathlib import Path

import pytest

from tests._collector_contract import ENV, OBS_NORM, check_batch, make_test_actor, run_contract, set_weights
from torchrl_irl import distributed
from torchrl_irl.distributed import RAY_LOOPBACK_ENV, ray_available
from torchrl_irl.trainers.adversarial_recipe import build_collector

ROOT = Path(__file__).resolve().parents[1]
needs_ray = pytest.mark.skipif(not ray_available(), reason='Ray is not installed (pip install -e ".[ray]")')


def _build(kind: str, actor, **kw):
    args = {"obs_norm": OBS_NORM, "num_envs": 2, "frames_per_batch": 64, "total_frames": 256, "seed": 0}
    args.update(kw)
    return build_collector(kind, ENV, actor, **args)


@pytest.mark.parametrize("kind", ["lean", "torchrl"])
def test_in_process_collectors_meet_the_batch_contract(kind):
    """Lean's TED layout [num_envs, T]; next obs == following obs; each batch run with the latest weights."""
    actor = make_test_actor(0)
    assert run_contract(_build(kind, actor), actor, num_envs=2, steps=32) == 2


def test_multisync_meets_the_batch_contract_only_with_pushed_weights():
    """Two worker processes (one env each): the contract holds; weights changed but not pushed are caught (the
    check can fail), and after ``update_policy_weights_()`` the workers run the new weights."""
    actor = make_test_actor(0)
    collector = _build("multisync", actor, num_workers=2, total_frames=64 * 4)
    try:
        it = iter(collector)
        check_batch(next(it), actor, num_envs=2, steps=32)
        set_weights(actor, 7)  # changed in the driver, not pushed: the workers keep their own copy (atomic)
        with pytest.raises(AssertionError):
            check_batch(next(it), actor, num_envs=2, steps=32)
        collector.update_policy_weights_()
        check_batch(next(it), actor, num_envs=2, steps=32)
    finally:
        collector.shutdown()


def test_async_meets_the_batch_layout():
    """collector=async (one worker collecting during the update) yields the same layout; with unchanged weights
    its log-probs are the actor's (its batches lag one update once the weights change, by design)."""
    actor = make_test_actor(0)
    collector = _build("async", actor, total_frames=64 * 2)
    try:
        for batch in collector:
            check_batch(batch, actor, num_envs=2, steps=32)
    finally:
        collector.shutdown()


def test_bad_collector_choices_say_what_is_allowed():
    actor = make_test_actor(0)
    with pytest.raises(ValueError, match="expected one of"):
        _build("mpi", actor)
    with pytest.raises(ValueError, match="divisor of num_envs=2"):
        _build("multisync", actor, num_workers=3)
    with pytest.raises(ValueError, match="runs one worker"):
        _build("async", actor, num_workers=2)


def test_ray_missing_says_exactly_what_to_install(monkeypatch):
    monkeypatch.setattr(distributed, "ray_available", lambda: False)
    with pytest.raises(ImportError, match=re.escape('pip install -e ".[ray]"')):
        _build("ray", make_test_actor(0), num_workers=2)


@needs_ray
def test_the_library_sets_rays_loopback_switch_itself(monkeypatch):
    import ray
    from ray._private import ray_constants, services

    monkeypatch.delenv(RAY_LOOPBACK_ENV, raising=False)
    monkeypatch.setattr(ray_constants, "ENABLE_RAY_CLUSTER", True)  # as a process started without the variable
    distributed.pin_ray_to_loopback()
    assert os.environ[RAY_LOOPBACK_ENV] == "0"  # the processes Ray spawns inherit it
    assert ray_constants.ENABLE_RAY_CLUSTER is False
    if not ray.is_initialized():
        assert distributed._is_loopback(services.get_node_ip_address())


# ----------------------------------------------------------------------------------------------------------------
# Ray: a local instance on 127.0.0.1, the batch contract and a GAIL smoke, every socket checked with `ss`
# ----------------------------------------------------------------------------------------------------------------

SS_LINE = re.compile(r"^(?P<netid>\S+)\s+(?P<state>\S+)\s+\d+\s+\d+\s+(?P<local>\S+)\s+(?P<peer>\S+)\s+(?P<proc>.*)$")


def _descendants(root: int) -> set[int]:
    children: dict[int, list[int]] = {}
    for stat in Path("/proc").glob("[0-9]*/stat"):
        try:
            fields = stat.read_text().rsplit(")", 1)[1].split()
        except OSError:
            continue
        children.setdefault(int(fields[1]), []).append(int(stat.parent.name))
    out, todo = set(), [root]
    while todo:
        pid = todo.pop()
        out.add(pid)
        todo.extend(children.get(pid, []))
    return out


def _host(address: str) -> str:
    host = address.rsplit(":", 1)[0].strip("[]")
    return host.split("%", 1)[0]


def _is_loopback(host: str) -> bool:
    if host == "*":
        return False  # a wildcard listener accepts connections on every interface
    ip = ipaddress.ip_address(host)
    if isinstance(ip, ipaddress.IPv6Address) and ip.ipv4_mapped is not None:
        ip = ip.ipv4_mapped
    return ip.is_loopback


def _sockets_of(pids: set[int]) -> list[tuple[str, str, str, str, int]]:
    out = subprocess.run(["ss", "-tuanpH"], capture_output=True, text=True, check=True).stdout
    rows = []
    for line in out.splitlines():
        m = SS_LINE.match(line.strip())
        if not m:
            continue
        owners = {int(p) for p in re.findall(r"pid=(\d+)", m["proc"])}
        if owners & pids:
            rows.append((m["netid"], m["state"], m["local"], m["peer"], min(owners & pids)))
    return rows


def test_loopback_check_rejects_other_addresses():
    assert _is_loopback("127.0.0.1") and _is_loopback("::ffff:127.0.0.1") and _is_loopback("::1")
    assert not _is_loopback("*") and not _is_loopback("0.0.0.0") and not _is_loopback("192.0.2.2")
    assert not _is_loopback("::ffff:192.0.2.2")


@needs_ray
@pytest.mark.skipif(shutil.which("ss") is None, reason="needs `ss` (iproute2) to check the sockets")
def test_ray_collector_on_loopback_only_meets_the_contract_and_runs_gail(tmp_path):
    """A fresh interpreter started without Ray's loopback switch (the library sets it) starts local Ray, runs the batch contract over
    RayCollector and a GAIL smoke to summary.json; meanwhile every TCP/UDP socket of it and of every process it
    spawned (GCS, raylet, workers) is polled with `ss`: all local and peer addresses are in 127.0.0.0/8."""
    env = {k: v for k, v in os.environ.items() if k != RAY_LOOPBACK_ENV}  # the library sets it itself
    env["RAY_USAGE_STATS_ENABLED"] = "0"
    env["PYTHONPATH"] = os.pathsep.join([str(ROOT), *filter(None, [os.environ.get("PYTHONPATH")])])
    cmd = [sys.executable, "-m", "tests._ray_smoke", str(tmp_path)]
    proc = subprocess.Popen(cmd, cwd=ROOT, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    seen: dict[tuple[str, str, str, str], int] = {}
    deadline = time.monotonic() + 480  # Ray starts slowly on 2 busy cores (240 s timed out at load 4-5)
    try:
        while proc.poll() is None and time.monotonic() < deadline:
            for row in _sockets_of(_descendants(proc.pid)):
                seen.setdefault(row[:4], row[4])
            time.sleep(0.2)
        assert proc.poll() is not None, "the Ray smoke did not finish in 480 s"
    finally:
        if proc.poll() is None:
            proc.kill()
    stdout, stderr = proc.communicate()
    assert proc.returncode == 0, stderr[-4000:]
    result = json.loads(stdout.strip().splitlines()[-1])
    assert result == {"contract_batches": 2, "env_steps": 512, "node_ip": "127.0.0.1"}, result
    summary = json.loads((tmp_path / "gail_Pendulum-v1_seed0" / "summary.json").read_text())
    assert summary["env_steps"] == 512 and summary["batches"] == 2
    listening = {pid for (_, state, _, _), pid in seen.items() if state == "LISTEN"}
    assert len(listening) >= 2, f"expected Ray's servers (GCS, raylet) among the sockets seen, got {seen}"
    outside = [
        row
        for row in seen
        if not _is_loopback(_host(row[2])) or (row[1] not in ("LISTEN", "UNCONN") and not _is_loopback(_host(row[3])))
    ]
    assert not outside, f"sockets outside 127.0.0.0/8: {outside}"


@pytest.mark.parametrize(
    ("collector", "num_workers"),
    [("torchrl", 1), pytest.param("multisync", 2, marks=pytest.mark.slow)],  # ~30 s of process start-up under load
)
def test_gail_checkpoints_and_resumes_with_episodes_restarted(tmp_path, caplog, collector, num_workers):
    """A TorchRL collector through the GAIL recipe: 2 batches, stop, resume to 4; the resumed run restores its
    counters and restarts the episodes in progress (and says so) -- the lean path's bitwise resume is not claimed."""
    from tests.recipes._adversarial import TINY
    from tests.recipes.conftest import load_recipe

    gail = load_recipe("gail")
    args = [*TINY, "discriminator_hidden_sizes=[16,16]", "policy_optimizer=ppo", f"collector={collector}"]
    args.append(f"num_workers={num_workers}")
    first = gail.main([*args, "total_frames=512", f"log_dir={tmp_path}"])
    assert first["env_steps"] == 512 and first["batches"] == 2
    with caplog.at_level("WARNING"):
        resumed = gail.main([*args, "total_frames=1024", "resume=true", f"log_dir={tmp_path}"])
    assert resumed["env_steps"] == 1024 and resumed["batches"] == 4 and resumed["env_steps_this_session"] == 512
    assert any("restarts the episodes in progress" in r.getMessage() for r in caplog.records)
