"""The library's layer order: every import of the library runs downhill, at module top, with no cycles.

Layers, lowest first (a module may import its own package and any lower layer, never a higher one)::

    expert_roots  →  integrity, config, torchrl_compat, expert_quality  →  devices, physics  →  envs, networks, tabular, cli  →  modules  →  eval, collectors, distributed  →  data
        →  rewards, metrics, dagger, control  →  objectives, conditional  →  trainers  →  console

``recipes/`` and ``benchmarks/`` sit above all of them. The test parses every module (so a function-local or
``TYPE_CHECKING``-only import cannot hide an upward edge) and also imports each one.
"""

from __future__ import annotations

import ast
import importlib
import re
from pathlib import Path

import pytest

import torchrl_irl

LAYERS = [
    {"expert_roots"},  # where experts live, read by the config's fast pre-check (no torch)
    {"integrity", "config", "torchrl_compat", "expert_quality"},
    {"devices", "physics"},
    {"envs", "networks", "tabular", "cli"},
    {"modules"},
    {"eval", "collectors", "distributed"},
    {"data"},
    {"rewards", "metrics", "dagger", "control"},
    {"objectives", "conditional"},
    {"trainers"},
    {"console"},  # the torchrl-irl command: it runs the recipes, which use every layer
]
ROOT = Path(torchrl_irl.__file__).parent
MODULES = sorted(
    ".".join(("torchrl_irl", *p.relative_to(ROOT).with_suffix("").parts)).removesuffix(".__init__")
    for p in ROOT.rglob("*.py")
)


def _unit(module: str) -> str:
    """The top-level piece of the library a module belongs to (``torchrl_irl.data.demos`` → ``data``)."""
    parts = module.split(".")
    return parts[1] if len(parts) > 1 else ""


def _layer(module: str) -> int:
    unit = _unit(module)
    for i, layer in enumerate(LAYERS):
        if unit in layer:
            return i
    raise AssertionError(f"{module}: its package {unit!r} has no layer; add it to LAYERS in {__file__}.")


def _path(module: str) -> Path:
    rel = Path(*module.split(".")[1:])
    return ROOT / rel / "__init__.py" if (ROOT / rel).is_dir() else (ROOT / rel).with_suffix(".py")


def _imports(module: str, path: Path | None = None) -> list[tuple[str, bool, int]]:
    """``(imported library module, at module top, line)`` for every import of the library in ``module``."""
    tree = ast.parse((path or _path(module)).read_text())
    top = set(map(id, tree.body))
    out = []
    for node in ast.walk(tree):
        names = []
        if isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            names = [node.module]
        elif isinstance(node, ast.Import):
            names = [a.name for a in node.names]
        for name in names:
            if name == "torchrl_irl" or name.startswith("torchrl_irl."):
                out.append((name, id(node) in top, node.lineno))
    return out


def test_every_package_has_a_layer():
    for module in MODULES:
        if module != "torchrl_irl":
            _layer(module)


def check_downhill(module: str, path: Path | None = None) -> None:
    for name, at_top, line in _imports(module, path):
        where = f"{module}:{line} imports {name}"
        assert at_top, f"{where} inside a function or block; import it at module top (or move the code down a layer)."
        assert name != "torchrl_irl", f"{where}: import the submodule it needs."
        if _unit(name) == _unit(module):
            continue
        assert _layer(name) < _layer(module), (
            f"{where}, a module of layer {_layer(name)} ({sorted(LAYERS[_layer(name)])}) from layer {_layer(module)}: "
            "a lower layer never imports a higher one (or a sibling of its own layer). Move the shared piece down."
        )


@pytest.mark.parametrize("module", MODULES)
def test_imports_run_downhill_at_module_top(module):
    if module != "torchrl_irl":
        check_downhill(module)
    importlib.import_module(module)


def test_no_import_cycles():
    graph = {m: {n for n, _, _ in _imports(m) if n in MODULES} for m in MODULES}
    state: dict[str, int] = {}

    def visit(m: str, stack: list[str]) -> None:
        state[m] = 1
        for n in graph[m]:
            if state.get(n) == 1:
                cycle = stack[stack.index(n) :] + [n] if n in stack else [m, n]
                raise AssertionError(f"import cycle: {' -> '.join(cycle)}")
            if n not in state:
                visit(n, [*stack, n])
        state[m] = 2

    for m in MODULES:
        if m not in state:
            visit(m, [m])


def test_the_checker_catches_what_it_forbids(tmp_path):
    # A data module reaching up into trainers, inside a function, then at top; a sibling of the same layer.
    path = tmp_path / "fake.py"
    path.write_text("def f():\n    from torchrl_irl.trainers.adversarial import AdversarialTrainer\n")
    with pytest.raises(AssertionError, match="inside a function"):
        check_downhill("torchrl_irl.data.fake", path)
    path.write_text("from torchrl_irl.trainers.adversarial import AdversarialTrainer\n")
    with pytest.raises(AssertionError, match="a lower layer never imports a higher one"):
        check_downhill("torchrl_irl.data.fake", path)
    path.write_text("from torchrl_irl.collectors import GymVectorCollector\n")
    with pytest.raises(AssertionError, match="a lower layer never imports a higher one"):
        check_downhill("torchrl_irl.eval", path)
    path.write_text("from torchrl_irl.data.demos import load_demos\nfrom torchrl_irl.envs import make_env\n")
    check_downhill("torchrl_irl.data.fake", path)


@pytest.mark.parametrize("module", MODULES)
def test_long_files_say_why(module):
    path = _path(module)
    lines = len(path.read_text().splitlines())
    if lines > 600:
        doc = ast.get_docstring(ast.parse(path.read_text())) or ""
        assert "Why this file is long" in doc, (
            f"{path.relative_to(ROOT.parent)} has {lines} lines: split it by responsibility, or say at its top "
            '("Why this file is long: ...") why it is one unit.'
        )


def _private_imports(path: Path) -> list[tuple[str, str, int]]:
    """``(module, name, line)`` for each ``from X import _name`` of the library, TorchRL or tensordict."""
    out = []
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            if node.module.split(".")[0] in ("torchrl_irl", "torchrl", "tensordict"):
                out += [(node.module, a.name, node.lineno) for a in node.names if a.name.startswith("_")]
    return out


@pytest.mark.parametrize("module", MODULES)
def test_private_names_stay_inside_their_module(module):
    """A private name of another library module is promoted or not used; TorchRL's go through torchrl_compat."""
    for source, name, line in _private_imports(_path(module)):
        where = f"{module}:{line} imports {name} from {source}"
        if source.split(".")[0] == "torchrl_irl":
            assert source == module or (source + ".__init__").startswith(module), (
                f"{where}: a private name stays inside its module; promote it (no underscore, documented) or move "
                "the code that needs it."
            )
        else:
            assert module == "torchrl_irl.torchrl_compat", (
                f"{where}: TorchRL's private helpers are reached through torchrl_irl.torchrl_compat only."
            )


def test_the_private_name_check_catches_what_it_forbids(tmp_path):
    path = tmp_path / "fake.py"
    path.write_text("from torchrl.objectives.utils import _reduce\nfrom torchrl_irl.tabular.mdp import _x\n")
    assert [(m, n) for m, n, _ in _private_imports(path)] == [
        ("torchrl.objectives.utils", "_reduce"),
        ("torchrl_irl.tabular.mdp", "_x"),
    ]


#: Library code that may hold a recipe's whole typed config: the run directory stores it in every manifest.
READS_WHOLE_CONFIG = {"torchrl_irl.trainers.common"}


def _typed_group(annotation: ast.expr | None) -> bool:
    """``cfg: CollectorConfig``: a typed group (a part's settings), not a recipe's config."""
    name = ast.unparse(annotation) if annotation is not None else ""
    return bool(re.fullmatch(r"[\w.]*[A-Z]\w*Config", name)) and name.rsplit(".", 1)[-1] != "Config"


def _config_reads(path: Path) -> list[int]:
    """Lines where a module names a recipe config: a ``cfg`` that is not a typed group parameter of its function."""
    tree = ast.parse(path.read_text())
    allowed: set[int] = set()  # ids of Name nodes inside functions whose cfg is a typed group
    lines = []
    for node in ast.walk(tree):
        if isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef):
            params = [*node.args.posonlyargs, *node.args.args, *node.args.kwonlyargs]
            typed = [a for a in params if a.arg == "cfg" and _typed_group(a.annotation)]
            if typed:
                allowed.update(id(n) for n in ast.walk(node) if isinstance(n, ast.Name) and n.id == "cfg")
                allowed.update(id(a) for a in typed)
    for node in ast.walk(tree):
        if isinstance(node, ast.arg) and node.arg == "cfg" and id(node) not in allowed:
            lines.append(node.lineno)
        elif isinstance(node, ast.Name) and node.id == "cfg" and id(node) not in allowed:
            lines.append(node.lineno)
    return sorted(set(lines))


def test_the_config_read_check_tells_a_typed_group_from_a_recipe_config(tmp_path):
    path = tmp_path / "fake.py"
    path.write_text("def f(cfg: CollectorConfig):\n    return cfg.total_frames\n")
    assert _config_reads(path) == []
    path.write_text("def f(cfg):\n    return cfg.total_frames\n")
    assert _config_reads(path) == [1, 2]
    path.write_text("def f(cfg: Config):\n    return cfg.run.seed\n")
    assert _config_reads(path) == [1, 2]


@pytest.mark.parametrize("module", [m for m in MODULES if not m.startswith("torchrl_irl.config")])
def test_the_library_reads_no_recipe_config(module):
    """Trainers, updates and collectors take built parts or typed groups (cfg.collector, cfg.eval), never a recipe's
    config: its keys are read in recipes/<algo>/train.py, where a reader sees every part being built."""
    if module in READS_WHOLE_CONFIG:
        return
    lines = _config_reads(_path(module))
    assert not lines, (
        f"{module} reads a recipe config (`cfg`) at lines {lines}: take the built part or the typed group it needs "
        "(e.g. make_collector(cfg.collector, ...)) and leave reading the config to the recipe."
    )


def _body_lines(node: ast.FunctionDef) -> int:
    body = node.body
    if body and isinstance(body[0], ast.Expr) and isinstance(getattr(body[0], "value", None), ast.Constant):
        body = body[1:]
    return 0 if not body else body[-1].end_lineno - body[0].lineno + 1


def _long_or_wide(path: Path) -> list[str]:
    """Functions over 80 lines of code or 10 parameters whose docstring (a constructor's: its class's) says no
    "Why"."""
    tree = ast.parse(path.read_text())
    parents = {child: node for node in ast.walk(tree) for child in ast.iter_child_nodes(node)}
    out = []
    for node in ast.walk(tree):
        if not isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef):
            continue
        a = node.args
        is_method = bool(a.args) and a.args[0].arg in ("self", "cls")
        params = len(a.posonlyargs) + len(a.args) + len(a.kwonlyargs) - int(is_method)
        lines = _body_lines(node)
        if lines <= 80 and params <= 10:
            continue
        owner = parents.get(node) if node.name == "__init__" else node
        if "Why" not in (ast.get_docstring(owner if isinstance(owner, ast.ClassDef) else node) or ""):
            out.append(f"{node.name} (line {node.lineno}: {lines} lines, {params} parameters)")
    return out


@pytest.mark.parametrize("module", MODULES)
def test_long_functions_and_wide_signatures_say_why(module):
    found = _long_or_wide(_path(module))
    assert not found, (
        f"{module}: {found} are over ~80 lines or ~10 parameters; split them, or say at the top of the docstring "
        "why (a line starting 'Why').",
    )
