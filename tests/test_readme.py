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
