"""README is the user's door: its example runs, and CI runs exactly its test command."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

from torchrl_irl.data import available_experts

ROOT = Path(__file__).resolve().parents[1]
README = (ROOT / "README.md").read_text()


def _block(tag: str) -> str:
    m = re.search(rf"<!-- example:{tag} -->\s*```python\n(.*?)```", README, flags=re.S)
    assert m, f"README has no example tagged {tag}"
    return m.group(1)


def test_ci_runs_readme_test_command():
    m = re.search(r"Test suite.*?```bash\n(.*?)\n```", README, flags=re.S)
    assert m, "README names no test command"
    command = m.group(1).strip()
    ci = (ROOT / ".ci" / "run").read_text().splitlines()
    assert command in [line.strip() for line in ci], f"{command!r} is not a line of .ci/run"


def test_readme_install_pins_cpu_torch_first():
    assert 'pip install torch==2.13.0 -e ".[dev]"' in README


@pytest.mark.skipif("Pendulum-v1" not in available_experts(), reason="Pendulum-v1 expert not shipped")
def test_readme_bc_example_runs_and_learns(capsys):
    namespace: dict = {}
    exec(compile(_block("bc"), "README.md:example:bc", "exec"), namespace)  # noqa: S102 - our own README
    from torchrl_irl.data import load_metadata

    meta = load_metadata("Pendulum-v1")
    result = namespace["result"]
    # Pendulum BC is bimodal per episode (a missed swing-up costs ~-1000): ask for a clear gain over random.
    floor = meta["random_return_mean"] + 0.3 * (meta["expert_return_mean"] - meta["random_return_mean"])
    assert result.mean_return > floor, result
    assert "BC return" in capsys.readouterr().out


def test_readme_dagger_example_runs_and_learns():
    """The example's loop does what its comments say, and the policy it trains reaches the commanded goals.

    Success rate of ``actor`` on 200 fresh episodes after the example, seeded with ``torch.manual_seed(seed)``
    before it runs, seeds 0 / 1 / 2: 0.99 / 0.805 / 1.0 (an untrained actor: 0.0).
    """
    import torch

    from tests.dagger.test_dagger_learning import _success

    torch.manual_seed(0)
    namespace: dict = {}
    exec(compile(_block("dagger"), "README.md:example:dagger", "exec"), namespace)  # noqa: S102 - our own README
    D, relabel = namespace["D"], namespace["relabel"]
    num_demos = D.round_counts()[0]
    assert num_demos > 0
    # D <- D u D_i: three rounds of 800 expert-labelled frames on top of the demos, one expert call per batch
    assert D.round_counts() == {0: num_demos, 1: 800, 2: 800, 3: 800}, D.round_counts()
    assert len(D) == num_demos + 3 * 800
    assert int(relabel.num_expert_calls) == 3
    success = _success(namespace["actor"], seed=5000)
    assert success >= 0.7, success


@pytest.mark.skipif("Pendulum-v1" not in available_experts(), reason="Pendulum-v1 expert not shipped")
def test_readme_own_demos_block_and_recipe_run(tmp_path, capsys):
    """README "Your own demonstrations": the block saves plain rollouts, the shown command trains on them."""
    import json
    import shlex

    from tests.recipes.conftest import load_recipe

    namespace: dict = {}
    exec(compile(_block("own-demos"), "README.md:example:own-demos", "exec"), namespace)  # noqa: S102
    demo_dir = namespace["demo_dir"]
    assert namespace["demos"].shape[0] == 800 and "4 episodes, 800 transitions" in capsys.readouterr().out
    assert not (demo_dir / "metadata.json").exists()
    m = re.search(r"<!-- example:own-demos-run -->\s*```bash\n(.*?)\n```", README, flags=re.S)
    assert m, "README shows no command for the user's demos"
    words = shlex.split(m.group(1))
    assert words[:2] == ["python", "recipes/bc/train.py"]
    argv = [f"demo_path={demo_dir}" if w.startswith("demo_path=") else w for w in words[2:]]
    tiny = ["num_steps=100", "val_interval=50", "eval_interval=100", "eval_episodes=1", "final_eval_episodes=1"]
    summary = load_recipe("bc").main([*argv, *tiny, "hidden_sizes=[16,16]", "num_threads=1", f"log_dir={tmp_path}"])
    saved = json.loads((tmp_path / "bc_Pendulum-v1_seed0" / "summary.json").read_text())
    assert saved["normalized_score"] is None and summary["normalized_score"] is None
    assert "raw env return" in saved["score_note"] and saved["demo_path"] == str(demo_dir)
    assert saved["demo_transitions"] > 0


@pytest.mark.skipif("Pendulum-v1" not in available_experts(), reason="Pendulum-v1 expert not shipped")
def test_readme_reward_artefact_block(tmp_path, capsys):
    """README "A learned reward is an artefact": from_run on an AIRL run directory, used in a TransformedEnv."""
    from tests.recipes._adversarial import TINY
    from tests.recipes.conftest import load_recipe

    args = [*TINY, "g_hidden_sizes=[16]", "h_hidden_sizes=[16]", "state_only=true", "total_frames=256"]
    load_recipe("airl").main([*args, f"log_dir={tmp_path}"])
    source = _block("reward-artefact")
    assert '"runs/airl_Pendulum-v1_seed0"' in source
    source = source.replace('"runs/airl_Pendulum-v1_seed0"', repr(str(tmp_path / "airl_Pendulum-v1_seed0")))
    namespace: dict = {}
    exec(compile(source, "README.md:example:reward-artefact", "exec"), namespace)  # noqa: S102 - our own README
    td = namespace["td"]
    assert td["next", "reward"].shape == (10, 1) and ("next", "env_reward") in td.keys(True)
    assert "AIRL reward" in capsys.readouterr().out


def test_readme_lean_collector_block_is_a_drop_in_without_warnings(capsys):
    """README "The fast path in your own TorchRL loop": both collectors in one loop, the TED keys a loss reads,
    and no InitTracker FutureWarning from Collector on a make_env env."""
    import warnings

    namespace: dict = {}
    with warnings.catch_warnings():
        warnings.simplefilter("error", FutureWarning)
        exec(compile(_block("lean-collector"), "README.md:example:lean-collector", "exec"), namespace)  # noqa: S102
    assert "yield 1000 frames" in capsys.readouterr().out
    ted = {"observation", "action", "action_log_prob"} | {
        ("next", k) for k in ("observation", "reward", "done", "terminated", "truncated")
    }
    assert ted <= set(namespace["batch"].keys(True, True)) and namespace["batch"].shape == (4, 250)
