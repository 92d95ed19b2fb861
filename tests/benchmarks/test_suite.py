"""The env-suite runner (``benchmarks/suite.py``): a cell runs the recipe's default command with only ``env=``, the
seed and result-free keys added; a refusal, a failure and a finished run each become the row they should; the
table renders scores, misses with their cause and "no expert yet" rows. No training runs here."""

from __future__ import annotations

import json
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[2]


@pytest.fixture(scope="module")
def suite(load_benchmark):
    return load_benchmark("suite")


def test_a_cell_runs_the_default_command_with_only_env_seed_and_result_free_keys(suite, tmp_path):
    from torchrl_irl.trainers.rundir import FREE_KEYS

    cells = suite.Cells(suite.NAME, tmp_path)
    for recipe in suite.RECIPES:
        cmd = suite.cell_command(recipe, "CartPole-v1", 3, cells)
        assert cmd[1] == str(REPO / "recipes" / recipe / "train.py")
        args = cmd[2:]
        assert args[:2] == ["env=CartPole-v1", "seed=3"]
        keys = [a.split("=", 1)[0] for a in args[2:]]
        assert set(keys) <= set(suite.ADDED_KEYS), keys
        cell = tmp_path / "runs" / "suite" / f"{recipe}_CartPole-v1_seed3"
        assert f"log_dir={cell}" in args and "resume=false" in args  # nothing to resume in a fresh cell
        config = (REPO / "recipes" / recipe / "config.yaml").read_text()
        for key in keys:  # every added key is the recipe's own, under the name it answers to
            assert f"{key}:" in config or f"[{key}]" in config, (recipe, key)
    # the keys added besides env= and seed= never change what a run computes
    assert set(suite.ADDED_KEYS) - {"seed"} <= FREE_KEYS
    assert suite.user_command("gail", "Hopper-v5") == ["python", "recipes/gail/train.py", "env=Hopper-v5"]


def _fake(suite, monkeypatch, code: str):
    monkeypatch.setattr(suite, "cell_command", lambda *a: [sys.executable, "-c", code])


def test_a_refusal_is_a_row_and_a_traceback_is_a_recorded_failure(suite, tmp_path, monkeypatch):
    cells = suite.Cells(suite.NAME, tmp_path)
    line = "error: env=CartPole-v1: dac needs continuous actions (SAC), this env has 2 discrete actions."
    _fake(suite, monkeypatch, f"import sys; print({line!r}); print('(add --debug)'); sys.exit(2)")
    row = suite.run_cell("dac", "CartPole-v1", 0, cells)
    assert row["status"] == "refused" and row["refusal"] == line and row["started"] is False
    assert row["user_command"] == "python recipes/dac/train.py env=CartPole-v1"

    _fake(suite, monkeypatch, "raise RuntimeError('boom in the collector')")
    with pytest.raises(suite.CellFailed, match="boom in the collector"):
        suite.run_cell("gail", "CartPole-v1", 0, cells)
    failure = json.loads((cells.cell_dir("gail_CartPole-v1_seed0") / "failure.json").read_text())
    assert failure["status"] == "failed" and any("Traceback" in x for x in failure["log_tail"])
    rows = suite.collect(cells, ["CartPole-v1", "Reacher-v5"], shipped={"CartPole-v1"})
    assert [r["status"] for r in rows] == ["failed", "no_expert"]


def test_a_finished_cell_reads_score_budget_and_env_defaults(suite, tmp_path, monkeypatch):
    cells = suite.Cells(suite.NAME, tmp_path)
    run = cells.run_dir("gail_CartPole-v1_seed0")
    summary = {"normalized_score": 0.95, "final_eval_return": 480.0, "expert_return_mean": 500.0,
               "random_return_mean": 20.0, "env_steps": 307200}  # fmt: skip
    code = (
        f"import json, pathlib; p = pathlib.Path({str(run)!r}); p.mkdir(parents=True);"
        f"(p / 'summary.json').write_text(json.dumps({summary!r}));"
        "(p / 'config.yaml').write_text('total_frames: 307200\\nframes_per_batch: 2048\\nnum_demos: 10\\n');"
        "print('... env_defaults INFO env default: total_frames=307200: 122880 × 2.5 (horizon 500/200)')"
    )
    _fake(suite, monkeypatch, code)
    row = suite.run_cell("gail", "CartPole-v1", 0, cells)
    assert row["status"] == "finished" and row["normalized_score"] == 0.95 and row["expert_return_mean"] == 500.0
    assert row["budget"] == {"total_frames": 307200, "frames_per_batch": 2048, "num_demos": 10, "env_steps": 307200}
    assert row["env_defaults"] == {"total_frames": "307200: 122880 × 2.5 (horizon 500/200)"}
    assert row["cpu_time_s"] >= 0 and len(row["load"]) == 2


def _row(recipe, env, seed, score, **extra):
    return {"recipe": recipe, "env": env, "seed": seed, "status": "finished", "normalized_score": score,
            "final_return": 1.0, "expert_return_mean": 2.0, "budget": {"total_frames": 614400, "num_demos": 10,
            "num_steps": 10000, "num_rounds": 5, "frames_per_round": 1000}, "wall_time_s": 120.0,
            "cpu_time_s": 60.0, "load": [[2.0, 2.0, 2.0], [3.0, 3.0, 3.0]], "machine": "test machine",
            "cell": {"commit": "abc1234"}, **extra}  # fmt: skip


def test_render_marks_pass_miss_and_causes(suite, monkeypatch):
    monkeypatch.setattr(suite, "CAUSES", {("gcl", "InvertedPendulum-v5", 0): "budget: still rising at the end"})
    monkeypatch.setattr(suite, "BC_NOTES", {"InvertedPendulum-v5": "compounding error: DAgger's row"})
    rows = [
        _row("gail", "InvertedPendulum-v5", 0, 0.97),
        _row("gcl", "InvertedPendulum-v5", 0, 0.41),
        _row("bc", "InvertedPendulum-v5", 0, 0.12),
        _row("airl", "Pendulum-v1", 0, 0.95),
        _row("airl", "Pendulum-v1", 1, 0.85),
        {
            "recipe": "dac",
            "env": "CartPole-v1",
            "seed": 0,
            "status": "refused",
            "started": False,
            "refusal": "error: env=CartPole-v1: dac needs continuous actions",
            "wall_time_s": 20.0,
            "cpu_time_s": 5.0,
            "machine": "test machine",
        },  # fmt: skip
        {"env": "Reacher-v5", "status": "no_expert"},
    ]
    text = suite.render(rows)
    head = text.split("Misses, refusals")[0]
    matrix = {}
    for line in head.splitlines():
        if " | " in line:
            cols = [c.strip(" |") for c in line.split(" | ")]
            matrix[cols[0]] = cols
    inv = matrix["InvertedPendulum-v5"]
    col = {name: i for i, name in enumerate(["env", "BC", "DAgger", "GAIL", "AIRL", "DAC", "GCL"])}
    assert "**0.97** ✓" in inv[col["GAIL"]] and "614.4k frames, 2.0 min (1.0 min CPU)" in inv[col["GAIL"]]
    assert "**0.41** ✗" in inv[col["GCL"]]
    assert "**0.12**<br>10k grad steps" in inv[col["BC"]] and "compounding error" in inv[col["BC"]]  # no mark
    assert "not run yet" in inv[col["DAgger"]]
    assert "**0.90 (0.95, 0.85)** ✗" in matrix["Pendulum-v1"][col["AIRL"]]  # one seed below 0.9: a miss
    assert "refused (pre-check)" in matrix["CartPole-v1"][col["DAC"]]
    assert matrix["Reacher-v5"].count("no expert yet") == 6
    assert "| InvertedPendulum-v5 | gcl | 0 | 0.410 < 0.7 | budget: still rising at the end |" in text
    assert "| Pendulum-v1 | airl | 1 | 0.850 < 0.9 | not examined yet |" in text
    assert "| CartPole-v1 | dac | 0 | error: env=CartPole-v1: dac needs continuous actions |" in text
    assert "| InvertedPendulum-v5 | bc |" not in text.split("with their cause")[1].split("Every cell")[0]  # BC: no miss
    assert "commit `" in text and "machine:" in text


def test_the_expert_note_is_recomputed_from_the_shipped_expert_it_was_scored_against(suite, monkeypatch):
    import torchrl_irl.data

    meta = {"env_id": "Reacher-v5", "expert_return_mean": -4.4, "random_return_mean": -42.4}
    monkeypatch.setattr(torchrl_irl.data, "load_metadata", lambda env: meta)
    same = {"status": "finished", "env": "Reacher-v5", "expert_return_mean": -4.4, "expert_note": "whose its (old)"}
    other = {"status": "finished", "env": "Reacher-v5", "expert_return_mean": -9.0, "expert_note": "the run's own"}
    suite._refresh_expert_note(same)
    suite._refresh_expert_note(other)
    assert same["expert_note"].startswith("normalised to the expert of Reacher-v5, whose convergence is unknown")
    assert other["expert_note"] == "the run's own"  # another expert than the shipped one: its run's words stand
