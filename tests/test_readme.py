"""README is the user's door: its example runs, it fits on a screen, and CI runs exactly its test command.

The other examples moved to the documentation pages; tests/test_docs.py runs them."""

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


def test_readme_fits_on_a_screen_and_links_into_the_docs():
    lines = README.splitlines()
    assert len(lines) <= 300, f"README.md has {len(lines)} lines: move detail into docs/"
    for target in re.findall(r"\]\((docs/[^)#]+)", README):
        assert (ROOT / target).exists(), f"README links to {target}, which does not exist"
