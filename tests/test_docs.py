"""Every code block of the documentation runs: each ``python`` block is executed (tagged ones with checks of what
they build), each shell command is checked against what it names (a recipe's overrides parsed by that recipe's own
schema, a benchmark's script and flags), and each included file is one a test runs."""

from __future__ import annotations

import functools
import re
import shlex
from pathlib import Path

import pytest

from torchrl_irl.data import available_experts

ROOT = Path(__file__).resolve().parents[1]
DOCS = ROOT / "docs"
PAGES = sorted(DOCS.rglob("*.md"))
FENCE = re.compile(r"(?:<!-- example:([\w-]+) -->\s*)?^```([\w{}-]*)[^\n]*\n(.*?)^```", flags=re.S | re.M)
# tagged python blocks and the test below that runs each (with its own checks)
TAGGED = {"dagger", "own-demos", "reward-artefact", "lean-collector", "own-env", "bc"}
# files pulled into a page with literalinclude, and the test that runs each
INCLUDED = {"examples/gail_ppo_loop.py": "tests/test_example_gail.py"}
NEEDS_PENDULUM = pytest.mark.skipif("Pendulum-v1" not in available_experts(), reason="Pendulum-v1 expert not shipped")


def _blocks(pages: list[Path]) -> list[tuple[Path, str | None, str, str]]:
    """(page, tag, language, source) of every fenced block of every page."""
    out = []
    for page in pages:
        for m in FENCE.finditer(page.read_text()):
            out.append((page, m.group(1), m.group(2), m.group(3)))
    return out


BLOCKS = _blocks(PAGES)
PYTHON = [(p, tag, src) for p, tag, lang, src in BLOCKS if lang == "python"]
# README's shell commands are checked too (its one python block runs in tests/test_readme.py)
SHELL = [(p, src) for p, _, lang, src in _blocks([*PAGES, ROOT / "README.md"]) if lang in ("bash", "sh", "console")]


def _id(page: Path) -> str:
    return page.relative_to(ROOT).as_posix()


def _block(tag: str, lang: str = "python") -> tuple[Path, str]:
    found = [(p, src) for p, t, lg, src in BLOCKS if t == tag and lg == lang]
    assert len(found) == 1, f"docs pages hold {len(found)} {lang} blocks tagged {tag!r}, expected one"
    return found[0]


def _exec(tag: str, source: str | None = None) -> dict:
    page, src = _block(tag)
    namespace: dict = {}
    exec(compile(source or src, f"{_id(page)}:example:{tag}", "exec"), namespace)  # noqa: S102 - our own docs
    return namespace


def test_docs_have_code_blocks():
    assert len(PYTHON) >= 6 and len(SHELL) >= 20, (len(PYTHON), len(SHELL))


def test_every_tagged_block_has_its_test():
    tags = {tag for _, tag, _ in PYTHON if tag}
    assert tags <= TAGGED, f"python blocks tagged {sorted(tags - TAGGED)} have no test in tests/test_docs.py"


@pytest.mark.parametrize(
    "page,source",
    [(p, src) for p, tag, src in PYTHON if tag is None],
    ids=[f"{_id(p)}:{i}" for i, (p, tag, _) in enumerate(PYTHON) if tag is None],
)
def test_untagged_python_block_runs(page, source):
    if 'load_dataset("torchrl_irl:Pendulum-v1"' in source and "Pendulum-v1" not in available_experts():
        pytest.skip("Pendulum-v1 expert not shipped")
    exec(compile(source, str(page), "exec"), {})  # noqa: S102 - our own docs


def test_included_files_are_run_by_tests():
    for page in PAGES:
        for target in re.findall(r"^```\{literalinclude\}\s+(\S+)", page.read_text(), flags=re.M):
            path = (page.parent / target).resolve().relative_to(ROOT).as_posix()
            assert path in INCLUDED, f"{_id(page)} includes {path}, which no test listed in INCLUDED runs"
            assert (ROOT / INCLUDED[path]).exists()


# ---------------------------------------------------------------------------------------------------- shell commands


def _commands(source: str) -> list[list[str]]:
    """The block's commands as words: continuation lines joined, comments and env assignments dropped."""
    text = re.sub(r"\\\n\s*", " ", source)
    out = []
    for line in text.splitlines():
        line = re.sub(r"(^|\s)#.*$", "", line).strip()
        if not line:
            continue
        words = shlex.split(line)
        while words and re.fullmatch(r"[A-Z_][A-Z0-9_]*=\S*", words[0]):
            words = words[1:]
        out.append(words)
    return out


@functools.cache
def _recipe_module(algo: str):
    from tests.recipes.conftest import load_recipe

    return load_recipe(algo)


def _check_recipe(algo: str, args: list[str]) -> None:
    from torchrl_irl.cli import preflight

    recipe = ROOT / "recipes" / algo / "train.py"
    assert recipe.exists(), f"no recipe {algo!r} (recipes/{algo}/train.py)"
    if "--help" in args or "-h" in args:
        return
    preflight(_recipe_module(algo).Config, [*args, "--debug"])  # raises the ConfigError


def _check_command(words: list[str]) -> None:
    head = words[0]
    if head == "python" and len(words) > 1 and words[1].startswith("recipes/"):
        m = re.fullmatch(r"recipes/(\w+)/train\.py", words[1])
        assert m, words
        _check_recipe(m.group(1), words[2:])
    elif head == "torchrl-irl":
        if len(words) > 1 and not words[1].startswith("-"):
            _check_recipe(words[1], words[2:])
    elif head == "python" and words[1:3] and words[1] == "-m" and words[2].startswith("torchrl_irl.recipes."):
        _check_recipe(words[2].rsplit(".", 1)[1], words[3:])
    elif head == "python" and len(words) > 1 and words[1].split("/")[0] in ("benchmarks", "scripts", "examples"):
        script = ROOT / words[1]
        assert script.exists(), f"{words[1]} does not exist"
        text = script.read_text()
        if script.parent.name == "benchmarks" and "_common" in text:  # shared argument helpers (_common.py)
            text += (ROOT / "benchmarks" / "_common.py").read_text()
        for flag in (w.split("=")[0] for w in words[2:] if w.startswith("--")):
            assert f'"{flag}"' in text, f"{words[1]} has no flag {flag}"
    elif head == "python" and words[1:3] in (["-m", "pytest"], ["-m", "sphinx"]):
        for path in (w.split("::")[0] for w in words[3:] if w.startswith("tests")):
            assert (ROOT / path).exists(), f"{path} does not exist"
    else:
        assert head in ("pip", "tensorboard", "ray", "apt-get"), f"unchecked command in the docs: {' '.join(words)}"


@pytest.mark.parametrize("page,source", SHELL, ids=[f"{_id(p)}:{i}" for i, (p, _) in enumerate(SHELL)])
def test_shell_block_commands_name_real_keys_and_scripts(page, source):
    for words in _commands(source):
        _check_command(words)


def test_a_bad_recipe_key_in_a_page_would_fail():
    """The check above is not vacuous: an unknown key or a badly typed value is refused."""
    from torchrl_irl.config import ConfigError

    with pytest.raises(ConfigError, match="total_framez"):
        _check_command(["python", "recipes/gail/train.py", "total_framez=10"])
    with pytest.raises(ConfigError, match="seed"):
        _check_command(["torchrl-irl", "dac", "seed=1.5"])
    with pytest.raises(AssertionError, match="--no-such-flag"):
        _check_command(["python", "benchmarks/dac.py", "--no-such-flag", "1"])


# ------------------------------------------------------------------------------------------------- tagged examples


def test_dagger_example_runs_and_learns():
    """The example's loop does what its comments say, and the policy it trains reaches the commanded goals.

    Success rate of ``actor`` on 200 fresh episodes after the example, seeded with ``torch.manual_seed(seed)``
    before it runs, seeds 0 / 1 / 2: 0.99 / 0.805 / 1.0 (an untrained actor: 0.0).
    """
    import torch

    from tests.dagger.test_dagger_learning import _success

    torch.manual_seed(0)
    namespace = _exec("dagger")
    D, relabel = namespace["D"], namespace["relabel"]
    num_demos = D.round_counts()[0]
    assert num_demos > 0
    # D <- D u D_i: three rounds of 800 expert-labelled frames on top of the demos, one expert call per batch
    assert D.round_counts() == {0: num_demos, 1: 800, 2: 800, 3: 800}, D.round_counts()
    assert len(D) == num_demos + 3 * 800
    assert int(relabel.num_expert_calls) == 3
    success = _success(namespace["actor"], seed=5000)
    assert success >= 0.7, success


@NEEDS_PENDULUM
def test_bc_example_matches_readme():
    """The compose page's BC example is README's (run there by tests/test_readme.py)."""
    readme = (ROOT / "README.md").read_text()
    m = re.search(r"<!-- example:bc -->\s*```python\n(.*?)```", readme, flags=re.S)
    assert m and _block("bc")[1] == m.group(1)


@NEEDS_PENDULUM
def test_own_demos_block_and_recipe_run(tmp_path, capsys):
    """howto/own-demos: the block saves plain rollouts, the shown command trains on them."""
    import json

    from tests.recipes.conftest import load_recipe

    namespace = _exec("own-demos")
    demo_dir = namespace["demo_dir"]
    assert namespace["demos"].shape[0] == 800 and "4 episodes, 800 transitions" in capsys.readouterr().out
    meta = json.loads((demo_dir / "metadata.json").read_text())  # derived by save_demos(..., env=env)
    assert meta["env_id"] == "Pendulum-v1" and meta["expert_return_mean"] > meta["random_return_mean"]
    assert json.loads((demo_dir / "demo_spec.json").read_text())["env_id"] == "Pendulum-v1"
    _, command = _block("own-demos-run", "bash")
    words = shlex.split(command)
    assert words[:2] == ["python", "recipes/bc/train.py"]
    argv = [f"demo_path={demo_dir}" if w.startswith("demo_path=") else w for w in words[2:]]
    tiny = ["num_steps=100", "val_interval=50", "eval_interval=100", "eval_episodes=1", "final_eval_episodes=1"]
    summary = load_recipe("bc").main([*argv, *tiny, "hidden_sizes=[16,16]", "num_threads=1", f"log_dir={tmp_path}"])
    saved = json.loads((tmp_path / "bc_Pendulum-v1_seed0" / "summary.json").read_text())
    assert saved["normalized_score"] == summary["normalized_score"] is not None and "score_note" not in saved
    assert saved["expert_return_mean"] == meta["expert_return_mean"] and saved["demo_path"] == str(demo_dir)
    assert saved["demo_transitions"] > 0


@NEEDS_PENDULUM
def test_reward_artefact_block(tmp_path, capsys):
    """concepts/learned-reward: from_run on an AIRL run directory, used in a TransformedEnv."""
    from tests.recipes._adversarial import TINY
    from tests.recipes.conftest import load_recipe

    args = [*TINY, "g_hidden_sizes=[16]", "h_hidden_sizes=[16]", "state_only=true", "total_frames=256"]
    load_recipe("airl").main([*args, f"log_dir={tmp_path}"])
    _, source = _block("reward-artefact")
    assert '"runs/airl_Pendulum-v1_seed0"' in source
    source = source.replace('"runs/airl_Pendulum-v1_seed0"', repr(str(tmp_path / "airl_Pendulum-v1_seed0")))
    import warnings

    import torchrl.envs  # noqa: F401 - its own import-time deprecation warnings are not the block's

    with warnings.catch_warnings():
        warnings.simplefilter("error")  # the pattern runs without a TorchRL warning (no nested TransformedEnv)
        td = _exec("reward-artefact", source)["td"]
    assert td["next", "reward"].shape == (10, 1) and ("next", "env_reward") in td.keys(True)
    assert "AIRL reward" in capsys.readouterr().out


def test_lean_collector_block_is_a_drop_in_without_warnings(capsys):
    """howto/compose "The lean collector": both collectors in one loop, the TED keys a loss reads, and no
    InitTracker FutureWarning from Collector on a make_env env."""
    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("error", FutureWarning)
        namespace = _exec("lean-collector")
    assert "yield 1000 frames" in capsys.readouterr().out
    ted = {"observation", "action", "action_log_prob"} | {
        ("next", k) for k in ("observation", "reward", "done", "terminated", "truncated")
    }
    assert ted <= set(namespace["batch"].keys(True, True)) and namespace["batch"].shape == (4, 250)


def test_own_env_block(capsys):
    """howto/own-env: a newly registered gymnasium id through make_env, save_demos and validate_demos."""
    namespace = _exec("own-env")
    demos = namespace["demos"]
    assert demos.shape[0] == 300 and int(demos["next", "truncated"].sum()) == 3
    assert not demos["next", "terminated"].any()
    assert "300 transitions, 3 truncated, 0 terminated" in capsys.readouterr().out


# ------------------------------------------------------------------------------------------------------ the pages


def test_every_page_is_in_the_toctree():
    index = (DOCS / "index.md").read_text()
    for page in PAGES:
        name = page.relative_to(DOCS).with_suffix("").as_posix()
        if name != "index":
            assert re.search(rf"^{re.escape(name)}$", index, flags=re.M), f"docs/{name}.md is in no toctree"


def test_every_public_package_is_in_the_api_reference():
    import pkgutil

    import torchrl_irl

    api = (DOCS / "api" / "index.rst").read_text()
    for info in pkgutil.iter_modules(torchrl_irl.__path__):
        if not info.name.startswith("_") and info.name != "recipes":
            assert f"   torchrl_irl.{info.name}\n" in api, f"torchrl_irl.{info.name} is missing from docs/api/index.rst"


@pytest.mark.parametrize("page", [ROOT / "README.md", *PAGES], ids=lambda p: p.relative_to(ROOT).as_posix())
def test_pages_do_not_speak_of_how_the_project_was_developed(page):
    text = page.read_text()
    for pattern in (r"\bsessions?\b", r"\bhelpers?\b", r"\bissue \d+", r"\bthe issue's\b"):
        assert not re.search(pattern, text, flags=re.I), f"{page.name}: {re.search(pattern, text, flags=re.I)[0]!r}"
