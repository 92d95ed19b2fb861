"""The MuJoCo one-demonstration cells of ``benchmarks/iq_learn.py``: a command for every env × method with one demo
and the 500k budget, the paper's settings on the IQ-Learn ones, the default invocation unchanged, and the second table
(the paper's fraction of its expert, "not run yet" for a missing cell). No training runs here."""

from __future__ import annotations

import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[2]
ENVS = ("Hopper-v5", "HalfCheetah-v5", "Walker2d-v5", "Ant-v5")


@pytest.fixture(scope="module")
def bench(load_benchmark):
    return load_benchmark("iq_learn")


def _keys(overrides: list[str]) -> dict[str, str]:
    pairs = [o.split("=", 1) for o in overrides]
    keys = [k for k, _ in pairs]
    assert len(keys) == len(set(keys)), f"a key given twice: {keys}"
    return dict(pairs)


def _help_keys(recipe: str) -> set[str]:
    """The keys a recipe's --help lists (its config schema), read from the recipe module."""
    import os
    import subprocess

    out = subprocess.run(
        [sys.executable, str(REPO / "recipes" / recipe / "train.py"), "--help"],
        capture_output=True,
        text=True,
        check=True,
        cwd=REPO,
        env={**os.environ, "PYTHONPATH": str(REPO)},
    ).stdout
    return {line.split()[0] for line in out.splitlines() if line.startswith("  ") and not line.startswith("   ")}


def test_every_mujoco_cell_has_a_one_demo_500k_command_the_recipe_knows(bench):
    assert bench.MUJOCO_ENVS == ENVS
    assert bench.MUJOCO_METHODS == ("iq-online", "sqil", "dac")
    known = {r: _help_keys(r) for r in ("iq_learn", "sqil", "dac")}
    for env in ENVS:
        for method in bench.MUJOCO_METHODS:
            recipe, overrides = bench.COMMANDS[(env, method)]
            assert recipe == {"iq-online": "iq_learn", "sqil": "sqil", "dac": "dac"}[method]
            keys = _keys(overrides)
            assert set(keys) <= known[recipe], set(keys) - known[recipe]
            assert keys["env"] == env and keys["num_demos"] == "1"
            budget = "num_steps" if recipe == "iq_learn" else "total_frames"
            assert int(keys[budget]) == 500_000 == bench.MUJOCO_FRAMES
            assert (keys["eval_interval"], keys["eval_episodes"], keys["final_eval_episodes"]) == ("25000", "5", "10")
            assert keys["checkpoint_interval"] == "25000"
            assert (keys["hidden_sizes"], keys["batch_size"]) == ("[256,256]", "256")
            assert int(keys["buffer_size"]) >= 500_000  # holds every frame, as the paper's 1e6 replay does
            assert "seed" not in keys and "log_dir" not in keys  # the cell adds them


def test_iq_learn_cells_take_the_papers_mujoco_settings(bench):
    loss = {"Hopper-v5": "v0", "Walker2d-v5": "v0", "HalfCheetah-v5": "value", "Ant-v5": "value"}
    alpha = {"Hopper-v5": "0.01", "Walker2d-v5": "0.01", "HalfCheetah-v5": "0.01", "Ant-v5": "0.001"}
    for env in ENVS:
        keys = _keys(bench.COMMANDS[(env, "iq-online")][1])
        assert keys["online"] == "true" and keys["regularizer"] == "all"
        assert (keys["value_loss"], keys["alpha"]) == (loss[env], alpha[env])
        assert (keys["actor_lr"], keys["critic_lr"]) == ("3e-5", "3e-4")
    for env in ENVS:
        for method in ("sqil", "dac"):
            assert _keys(bench.COMMANDS[(env, method)][1])["lr"] == "3e-4"


def test_the_default_invocation_is_still_the_pendulum_cartpole_table(bench, tmp_path, monkeypatch):
    assert bench.ENVS == ("Pendulum-v1", "CartPole-v1")
    assert bench.METHODS == ("iq-offline", "iq-online", "bc")
    assert {s for e in bench.ENVS for s in bench.SEEDS[e]} == {0, 1, 2}
    assert bench.SEEDS["Hopper-v5"] == bench.SEEDS["HalfCheetah-v5"] == (0, 1, 2)
    assert bench.SEEDS["Walker2d-v5"] == bench.SEEDS["Ant-v5"] == (0,)
    # a pair with no command is refused with one line naming it, before anything runs
    with pytest.raises(SystemExit):
        bench.main(["--envs", "Hopper-v5", "--methods", "bc", "--root", str(tmp_path)])
    assert "Hopper-v5/bc" in bench._pairs_error(["Hopper-v5"], ["bc", "dac"])
    assert bench._pairs_error(list(ENVS), ["iq-online", "sqil", "dac"]) is None


def _row(env: str, method: str, seed: int, score: float, *, commit: str = "abc1234") -> dict:
    return {
        "env": env,
        "method": method,
        "seed": seed,
        "num_demos": 1,
        "normalized_score": score,
        "expert_return_mean": 3003.8,
        "env_steps": 500000,
        "steps": 500000,
        "command": "x",
        "load_1min": 2.0,
        "cell": {
            "id": f"iq_learn_{env}_{method}_1demo_seed{seed}",
            "commit": commit,
            "machine": {"cpu": "AMD EPYC", "cores": 2},
            "wall_time_s": 7200.0,
        },
    }


def _table_row(text: str, env: str, method: str) -> list[str]:
    found = [line for line in text.splitlines() if line.startswith(f"| {env} | {method} |")]
    assert len(found) == 1, found
    return [c.strip() for c in found[0].strip("|").split("|")]


def test_render_gives_the_papers_fraction_and_not_run_yet(bench):
    rows = [_row("Hopper-v5", "iq-online", 0, 0.95), _row("Hopper-v5", "iq-online", 1, 0.85)]
    text = bench.render(rows, invocation_s=None)
    assert "### IQ-Learn from one demonstration" not in text  # no Pendulum/CartPole rows: that table is left out
    hop = _table_row(text, "Hopper-v5", "iq-online")
    # env, method, seeds, scores, mean, our expert, paper return (its expert), paper fraction, env steps, wall
    assert hop[2] == "0, 1 (2: not run yet)"
    assert hop[3] == "0.950, 0.850" and hop[4] == "0.900"
    assert hop[5] == "3004"
    assert hop[6] == "3546 (3533)" and hop[7] == f"{3546 / 3533:.2f}" == "1.00"
    assert hop[8] == "500000" and hop[9] == "120.0 min"
    dac = _table_row(text, "Ant-v5", "dac")
    assert dac[2] == "0" and dac[3] == "not run yet" and dac[7] == f"{1438 / 4700:.2f}" == "0.31"
    sqil = _table_row(text, "HalfCheetah-v5", "sqil")
    assert sqil[3] == "not run yet" and sqil[6] == sqil[7] == "—"  # the paper has no SQIL number
    assert "raw returns" in text and "abc1234" in text
    # every cell is a row before any runs
    empty = bench.render([], invocation_s=None)
    for env in ENVS:
        for method in bench.MUJOCO_METHODS:
            assert _table_row(empty, env, method)[3] == "not run yet"
    assert "No cell run yet" in empty


def test_render_keeps_the_small_table_apart(bench):
    small = _row("CartPole-v1", "bc", 0, 1.0, commit="small00")
    mujoco = _row("Walker2d-v5", "dac", 0, 0.5, commit="mujoco0")
    text = bench.render([small, mujoco], invocation_s=None)
    first, second = text.split("### Online IQ-Learn, SQIL and DAC")
    assert "| CartPole-v1 | bc |" in first and "Walker2d-v5" not in first
    assert "mujoco0" not in first and "small00" not in second  # each table's footer names its own cells
    assert _table_row(second, "Walker2d-v5", "dac")[3] == "0.500"


def test_learning_curves_are_drawn_once_a_cell_has_one(bench, tmp_path):
    pytest.importorskip("matplotlib")
    curve = [[25_000, 100.0, 0.1], [50_000, 3000.0, 0.8], [75_000, 4000.0, 1.0]]
    rows = [{**_row("HalfCheetah-v5", "iq-online", 0, 0.97), "eval_curve": curve}, _row("Ant-v5", "dac", 0, 0.3)]
    text = bench.render(rows, invocation_s=None)
    assert f"]({bench.MUJOCO_PNG})" in text
    png = bench.plot_mujoco(rows, tmp_path / bench.MUJOCO_PNG)
    assert png is not None and png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert bench.plot_mujoco([_row("Ant-v5", "dac", 0, 0.3)], tmp_path / "none.png") is None  # no curve yet
    assert not (tmp_path / "none.png").exists()
    assert f"]({bench.MUJOCO_PNG})" not in bench.render([_row("Ant-v5", "dac", 0, 0.3)], invocation_s=None)


def test_every_offline_cell_has_a_command_the_recipe_knows(bench):
    assert bench.OFFLINE_DEMOS == (1, 4, 25) and bench.OFFLINE_METHODS == ("iq-offline", "bc")
    known = {r: _help_keys(r) for r in ("iq_learn", "bc")}
    for env in ENVS:
        online = _keys(bench.COMMANDS[(env, "iq-online")][1])
        for n in bench.OFFLINE_DEMOS:
            recipe, overrides = bench.OFFLINE_COMMANDS[(env, "iq-offline", n)]
            keys = _keys(overrides)
            assert recipe == "iq_learn" and set(keys) <= known[recipe], set(keys) - known[recipe]
            assert (keys["env"], keys["num_demos"], keys["online"]) == (env, str(n), "false")
            assert keys["value_loss"] == "value_expert"  # expert states only: no agent rows offline
            for same in ("alpha", "actor_lr", "critic_lr", "hidden_sizes", "batch_size"):
                assert keys[same] == online[same], same  # the online cells' settings
            assert int(keys["num_steps"]) == bench.OFFLINE_STEPS
            recipe, overrides = bench.OFFLINE_COMMANDS[(env, "bc", n)]
            keys = _keys(overrides)
            assert recipe == "bc" and set(keys) <= known[recipe], set(keys) - known[recipe]
            assert (keys["env"], keys["num_demos"]) == (env, str(n))
    assert bench._pairs_error(list(ENVS), ["iq-offline", "bc"], offline=True) is None
    assert "Hopper-v5/dac" in bench._pairs_error(["Hopper-v5"], ["dac"], offline=True)


def test_offline_table_puts_iq_learn_beside_bc_per_demo_count(bench):
    def offline(env, method, n, score, seed=0):
        row = _row(env, method, seed, score)
        return {**row, "num_demos": n, "table": "offline", "cell": {**row["cell"], "id": f"{env}{method}{n}{seed}"}}

    rows = [
        offline("Hopper-v5", "bc", 4, 0.58),
        offline("Hopper-v5", "iq-offline", 4, 0.70),
        offline("HalfCheetah-v5", "bc", 25, 0.97),
        offline("HalfCheetah-v5", "iq-offline", 25, 0.50),
        offline("Ant-v5", "bc", 1, 0.30),
        offline("Ant-v5", "iq-offline", 1, 0.10),
        _row("Hopper-v5", "iq-online", 0, 0.95),  # the one-demo table's row stays there
    ]
    text = bench.render(rows, invocation_s=None)
    _, table = text.split("### Offline IQ-Learn beside BC")

    def line(env, n):
        found = [x for x in table.splitlines() if x.startswith(f"| {env} | {n} |")]
        assert len(found) == 1, found
        return [c.strip() for c in found[0].strip("|").split("|")]

    assert line("Hopper-v5", 4)[2:5] == ["0.580 (0.580)", "0.700 (0.700)", "yes"]
    assert line("HalfCheetah-v5", 25)[4] == "no (BC ≥ 0.9: no target)"
    assert line("Ant-v5", 1)[4] == "**no**"
    assert line("Walker2d-v5", 4)[2:5] == ["not run yet", "not run yet", "—"]
    assert "iq-online" not in table and "| Hopper-v5 | iq-online |" in text
    assert "python recipes/iq_learn/train.py env=<env> num_demos=<n> online=false" in table
