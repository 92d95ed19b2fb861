"""Shared helpers for benchmarks: recipe loading, machine/commit stamp, markdown tables, child runs with their CPU
and load, the scaffolding of paired runs (two sides per seed, interleaved: ``density.py``, ``preferences.py``), and
the results root with its finished cells (:class:`Cells`), so a long benchmark outlives a stop.

Every runner that launches training runs keeps them under one results root (``--root``, else
``$TORCHRL_IRL_BENCH_ROOT``, else ``benchmarks/results``)::

    <root>/<name>.md, <name>_raw.json, <name>.png      the tables, re-rendered from the finished cells
    <root>/runs/<name>/<cell>/run/                      the cell's recipe run (TensorBoard, checkpoints)
    <root>/runs/<name>/<cell>/cell.json                 the cell's finished record: its raw row, written
                                                        atomically when the cell ends, with commit, machine and
                                                        wall time
    <root>/runs/<name>/<cell>/attempts.json             when each attempt of the cell ran

A rerun of the same command skips the finished cells and resumes an unfinished one from its newest intact
checkpoint (its recipe runs with ``resume=true``), so a benchmark killed at any point (even SIGKILL) continues where
it stopped. ``runs/`` is git-ignored; the tables and raw JSON beside it are what the repository keeps.
"""

from __future__ import annotations

import argparse
import importlib.util
import json
import logging
import os
import platform
import re
import resource
import subprocess
import sys
import tempfile
import threading
import time
from collections.abc import Callable, Iterable, Sequence
from pathlib import Path
from typing import Any

import torch

ROOT = Path(__file__).resolve().parents[1]
RESULTS = ROOT / "benchmarks" / "results"
#: where a results root can be set for every runner at once (``--root`` wins)
ROOT_ENV = "TORCHRL_IRL_BENCH_ROOT"


def load_recipe(name: str):
    path = ROOT / "recipes" / name / "train.py"
    spec = importlib.util.spec_from_file_location(f"recipe_{name}", path)
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module
    spec.loader.exec_module(module)
    return module


def commit() -> str:
    try:
        sha = subprocess.check_output(["git", "rev-parse", "--short", "HEAD"], cwd=ROOT, text=True).strip()
        # A benchmark's own outputs (benchmarks/results) are not code: writing them does not make the run "dirty".
        dirty = subprocess.check_output(
            ["git", "status", "--porcelain", "--untracked-files=no", "--", ".", ":!benchmarks/results"],
            cwd=ROOT,
            text=True,
        )
        return sha + ("+dirty" if dirty.strip() else "")
    except (OSError, subprocess.CalledProcessError):
        return "unknown"


def _cpu_model() -> str:
    cpu = platform.processor() or "cpu"
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return cpu


def machine() -> str:
    return f"{_cpu_model()}, {os.cpu_count()} cores, torch {torch.__version__}, {platform.system()}"


def machine_info() -> dict[str, Any]:
    """The machine a cell ran on: CPU model, cores, torch/torchrl/tensordict/Python versions, OS."""
    import tensordict
    import torchrl

    return {
        "cpu": _cpu_model(),
        "cores": os.cpu_count(),
        "torch": torch.__version__,
        "torchrl": torchrl.__version__,
        "tensordict": tensordict.__version__,
        "python": platform.python_version(),
        "system": platform.system(),
    }


_START_COMMIT = commit()  # the code a benchmark runs is the code at its start


def stamp() -> str:
    """``commit `<sha>`, machine: ...``: the commit the benchmark started from (and HEAD, if it moved since)."""
    now = commit()
    moved = f" (HEAD at the end: `{now}`)" if now != _START_COMMIT else ""
    return f"commit `{_START_COMMIT}`{moved}, machine: {machine()}"


def bench_command(script: str) -> str:
    """``python benchmarks/<script> <this invocation's arguments>``: the command a results file names."""
    return f"python benchmarks/{script} " + " ".join(sys.argv[1:])


def provenance(command: str, *, with_stamp: bool = True) -> dict[str, str]:
    """The head of a raw results file: ``commit``, ``machine``, ``stamp`` (:func:`stamp`; left out when
    ``with_stamp`` is false) and ``command``."""
    head = {"commit": commit(), "machine": machine()}
    if with_stamp:
        head["stamp"] = stamp()
    return {**head, "command": command}


def commit_line(raw: dict) -> str:
    """``commit `<sha>` (HEAD at the end: `<sha>`), machine: ...`` from a raw file's ``commit``, ``machine`` and
    ``commit_at_end`` (the HEAD part only when that differs): :func:`stamp` of a run that has ended."""
    moved = raw.get("commit_at_end", raw["commit"])
    return (
        f"commit `{raw['commit']}`"
        + (f" (HEAD at the end: `{moved}`)" if moved != raw["commit"] else "")
        + f", machine: {raw['machine']}"
    )


def uptime() -> str:
    """``uptime``'s line: the machine's load when a run starts or ends (a table shows :func:`load_average`)."""
    return subprocess.run(["uptime"], capture_output=True, text=True, check=False).stdout.strip()


def load_average(uptime_line: str) -> str:
    """The 1, 5 and 15 min load averages of an :func:`uptime` line."""
    return uptime_line.split("load average:")[-1].strip()


def run_child(cmd: list[str]) -> tuple[subprocess.CompletedProcess, float, float]:
    """Run ``cmd`` in the repository root, its output captured: the process, its wall s and its CPU s (its own,
    ``RUSAGE_CHILDREN``). A non-zero exit raises ``RuntimeError`` naming the command, with the end of its stderr."""
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.perf_counter()
    proc = subprocess.run(cmd, capture_output=True, text=True, check=False, cwd=ROOT)
    wall = time.perf_counter() - t0
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    if proc.returncode != 0:
        raise RuntimeError(f"{' '.join(cmd)} failed:\n{proc.stderr[-3000:]}")
    return proc, wall, cpu


def mean_std(xs: list[float]) -> str:
    t = torch.tensor(xs, dtype=torch.float64)
    std = float(t.std(unbiased=False)) if len(xs) > 1 else 0.0
    return f"{float(t.mean()):.2f} ± {std:.2f}"


def write_result(name: str, text: str, root: Path | None = None) -> Path:
    """Write a table or raw file under ``root`` (default ``benchmarks/results``), atomically."""
    root = RESULTS if root is None else Path(root)
    root.mkdir(parents=True, exist_ok=True)
    path = root / name
    atomic_write(path, text)
    return path


def atomic_write(path: Path, text: str) -> None:
    """``path`` holds either its old content or ``text``, never a part (temp file + ``os.replace``)."""
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.")
    try:
        with os.fdopen(fd, "w") as f:
            f.write(text)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def add_root_argument(parser: argparse.ArgumentParser) -> None:
    """``--root``: the results root (tables, raw JSON, runs and finished cells); see :func:`results_root`."""
    parser.add_argument(
        "--root",
        default=None,
        help=f"results root: tables, raw JSON, runs/ and finished cells (default ${ROOT_ENV}, else "
        "benchmarks/results). Rerun the same command with the same root to continue a stopped benchmark.",
    )


def results_root(value: str | os.PathLike | None = None) -> Path:
    """The results root: ``value`` (``--root``), else ``$TORCHRL_IRL_BENCH_ROOT``, else ``benchmarks/results``."""
    chosen = value if value not in (None, "") else os.environ.get(ROOT_ENV) or None
    if chosen is None:
        return RESULTS
    path = Path(chosen).expanduser().resolve()
    if path.exists() and not path.is_dir():
        raise SystemExit(f"--root / ${ROOT_ENV}={chosen}: {path} is a file; expected a directory.")
    return path


_SAFE = re.compile(r"[^A-Za-z0-9._=+-]+")


def cell_id(*parts: Any) -> str:
    """A cell's directory name from its key parts (``gail``, ``Hopper-v5``, ``seed0``): safe characters only."""
    text = "_".join(str(p) for p in parts)
    return _SAFE.sub("-", text).strip("-.") or "cell"


class Cells:
    """The finished and unfinished cells of one benchmark under a results root (module docstring: the layout).

    Args:
        name: the benchmark's results stem (``adversarial``, ``bc``, ...).
        root: the results root (:func:`results_root`).

    Keyword Args:
        directory: where the cells live instead of ``<root>/runs/<name>`` (a runner's own ``--log-root``).

    A cell runs through :meth:`run`: a finished one (its ``cell.json`` exists) returns its row without running;
    otherwise ``fn(cell_dir)`` runs it (a recipe given :meth:`recipe_args` resumes from its own newest checkpoint)
    and the returned row is written atomically with the cell's record (``row["cell"]``): id, commit, machine,
    wall time over all attempts, the attempts' start times and the checkpoint step it resumed from.
    """

    RECORD = "cell.json"
    ATTEMPTS = "attempts.json"
    RUN = "run"
    HEARTBEAT_S = 5.0

    def __init__(self, name: str, root: Path, *, directory: Path | None = None) -> None:
        self.name, self.root = name, Path(root)
        self.dir = Path(directory) if directory is not None else self.root / "runs" / name
        self.ran: list[str] = []  # cells this invocation ran (or finished)
        self.skipped: list[str] = []  # cells found finished and not run again

    def cell_dir(self, cell: str) -> Path:
        return self.dir / cell

    def run_dir(self, cell: str) -> Path:
        """The cell's recipe run directory (``log_dir=<cell dir> run_name=run``)."""
        return self.cell_dir(cell) / self.RUN

    def recipe_args(self, cell: str, run_name: str = RUN) -> list[str]:
        """The overrides that put a recipe run in the cell (``<cell dir>/<run_name>``) and, when it holds a
        checkpoint, continue it from the newest intact one (``resume=true``)."""
        resume = self._resume_step(cell, run_name) is not None
        return [f"log_dir={self.cell_dir(cell)}", f"run_name={run_name}", f"resume={str(resume).lower()}"]

    def finished(self, cell: str) -> dict | None:
        path = self.cell_dir(cell) / self.RECORD
        return json.loads(path.read_text()) if path.exists() else None

    def rows(self) -> list[dict]:
        """Every finished row under this benchmark's root, in cell order (what the tables are rendered from)."""
        if not self.dir.is_dir():
            return []
        records = sorted(self.dir.glob(f"*/{self.RECORD}"))
        return [json.loads(p.read_text()) for p in records]

    def _resume_step(self, cell: str, run_name: str | None = None) -> int | None:
        """The step of the newest intact checkpoint of the cell's run ``run_name`` (any of its runs: ``None``)."""
        from torchrl_irl.trainers.rundir import intact_checkpoints

        pattern = f"{run_name}/checkpoints" if run_name is not None else "*/checkpoints"
        steps = []
        for folder in sorted(self.cell_dir(cell).glob(pattern)):
            found = intact_checkpoints(folder, move_aside=False) if folder.is_dir() else []
            if found:
                steps.append(int(found[0].name.rsplit("-", 1)[-1]))
        return max(steps) if steps else None

    def run(self, cell: str, fn: Callable[[Path], dict], *, key: dict[str, Any] | None = None) -> dict:
        """The cell's row: read back when finished, else run ``fn(cell_dir)`` and record it (atomically)."""
        done = self.finished(cell)
        if done is not None:
            self.skipped.append(cell)
            return done
        attempt = self.begin(cell, key=key)
        try:
            row = fn(self.cell_dir(cell))
        finally:
            attempt.close()
        return attempt.finish(row)

    def begin(self, cell: str, *, key: dict[str, Any] | None = None) -> CellAttempt:
        """Start an attempt of an unfinished cell (for runners that run cells in parallel; :meth:`run` otherwise):
        ``attempt.finish(row)`` when it ends, ``attempt.close()`` on the way out either way."""
        return CellAttempt(self, cell, key or {})

    def report(self) -> str:
        """``"n cells run, m finished ones kept"`` for a table's footnote."""
        return (
            f"{len(self.ran)} cells run by this invocation, {len(self.skipped)} finished ones kept (under {self.dir})"
        )


class CellAttempt:
    """One attempt of a cell: its start in ``attempts.json``, a heartbeat while it runs, its record at the end."""

    def __init__(self, cells: Cells, cell: str, key: dict[str, Any]) -> None:
        self.cells, self.cell, self.key = cells, cell, key
        self.folder = cells.cell_dir(cell)
        self.folder.mkdir(parents=True, exist_ok=True)
        self.path = self.folder / Cells.ATTEMPTS
        self.attempts = json.loads(self.path.read_text()) if self.path.exists() else []
        self.resumed_from = cells._resume_step(cell)
        now = time.time()
        self.attempts.append(
            # the code of this attempt: a cell run in a subprocess reads the checkout as it is when it starts
            {"start": now, "end": now, "commit": commit(), "resumed_from_step": self.resumed_from}
        )
        self._write()
        self._t0 = time.perf_counter()
        self._stop = threading.Event()
        self._beat = threading.Thread(target=self._heartbeat, daemon=True)
        self._beat.start()

    def _write(self) -> None:
        atomic_write(self.path, json.dumps(self.attempts, indent=1) + "\n")

    def _heartbeat(self) -> None:  # a killed attempt's end is known to HEARTBEAT_S
        while not self._stop.wait(Cells.HEARTBEAT_S):
            self.attempts[-1]["end"] = time.time()
            self._write()

    def close(self) -> None:
        if not self._stop.is_set():
            self._stop.set()
            self._beat.join()
            self.attempts[-1]["end"] = time.time()
            self._write()

    def finish(self, row: dict) -> dict:
        """Write the cell's finished record (``row`` + its ``cell`` record) atomically and return it."""
        self.close()
        last = self.attempts[-1]["end"] - self.attempts[-1]["start"]
        row = dict(row)
        row["cell"] = {
            "benchmark": self.cells.name,
            "id": self.cell,
            "key": self.key,
            "commit": self.attempts[-1]["commit"],
            "commits": sorted({s["commit"] for s in self.attempts}),
            "machine": machine_info(),
            # earlier attempts: start to their last heartbeat (a killed one's end is known to HEARTBEAT_S)
            "wall_time_s": sum(s["end"] - s["start"] for s in self.attempts),
            "wall_time_s_last_attempt": last,
            "attempts": len(self.attempts),
            "resumed_from_step": self.resumed_from,
            "finished_at": time.strftime("%Y-%m-%d %H:%M:%S UTC", time.gmtime()),
        }
        atomic_write(self.folder / Cells.RECORD, json.dumps(row, indent=1, default=float) + "\n")
        self.cells.ran.append(self.cell)
        return row


# Paired runs (benchmarks/density.py, benchmarks/preferences.py): two sides per seed, interleaved in one invocation,
# each run a cell with ``uptime`` before and after it; the table ends with that load, the stamp and the command.


def add_env_seed_arguments(
    parser: argparse.ArgumentParser, envs: Iterable[str], *, seeds_help: str | None = None
) -> None:
    """``--env`` (one of ``envs``, default Pendulum-v1) and ``--seeds`` (default 0 1 2)."""
    parser.add_argument("--env", default="Pendulum-v1", choices=sorted(envs))
    parser.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2], help=seeds_help)


def add_sides_argument(parser: argparse.ArgumentParser, flag: str, sides: Sequence[str], noun: str) -> None:
    """``flag`` (``--algos``, ``--impls``): run only these of ``sides`` (default all), so that two invocations can
    share one benchmark's cells."""
    parser.add_argument(
        flag,
        nargs="+",
        default=list(sides),
        choices=list(sides),
        help=f"run these {noun} only (invocations on other cells may run beside it)",
    )


def add_output_arguments(parser: argparse.ArgumentParser, *, render_help: str) -> None:
    """``--render-only`` (re-render the table, run nothing; ``render_help`` says from what) and ``--root``."""
    parser.add_argument("--render-only", action="store_true", help=render_help)
    add_root_argument(parser)


def interleaved(seeds: Iterable[int], sides: tuple[str, str]) -> list[tuple[int, str]]:
    """Every ``(seed, side)`` in run order: both sides per seed, ``sides[0]`` first on even positions and
    ``sides[1]`` first on odd ones, so that neither side always runs in the later window of a shared machine."""
    first, second = sides
    order = ((first, second), (second, first))
    return [(seed, side) for i, seed in enumerate(seeds) for side in order[i % 2]]


def report_cell(seed: int, side: str, score: float, cpu_s: float) -> None:
    """One finished cell on stdout: ``seed <s> <side>: score <x>, <n> CPU s``."""
    print(f"seed {seed} {side}: score {score:.3f}, {cpu_s:.0f} CPU s", flush=True)  # noqa: T201


def load_and_command_lines(raw: dict, side_key: str) -> list[str]:
    """A paired table's last lines: the load before each run (``seed <s> <run[side_key]>: <load averages>``), the
    raw file's stamp and its command."""
    loads = "; ".join(f"seed {r['seed']} {r[side_key]}: {load_average(r['uptime_before'])}" for r in raw["runs"])
    return [f"Load (`uptime`) before each run: {loads}.", f"{raw['stamp']}.", f"Command: `{raw['command']}`", ""]


def render_from_raw(name: str, render: Callable[[dict], str], root: Path) -> Path:
    """Re-render ``<root>/<name>.md`` from ``<root>/<name>_raw.json`` (a runner's ``--render-only``)."""
    return write_result(f"{name}.md", render(json.loads((root / f"{name}_raw.json").read_text())), root)


def write_tables(name: str, raw: dict, render: Callable[[dict], str], root: Path) -> str:
    """Write ``<root>/<name>_raw.json``, then the table rendered from it, ``<root>/<name>.md``, and print the table."""
    write_result(f"{name}_raw.json", json.dumps(raw, indent=2) + "\n", root)
    text = render(raw)
    print(text)  # noqa: T201 - benchmarks report on stdout
    write_result(f"{name}.md", text, root)
    return text


def stop_on_graceful(fn: Callable[[], Any]) -> Any:
    """Run ``fn``; a recipe's graceful stop (SIGTERM/SIGINT: it checkpointed) ends the benchmark with exit 0 and
    the hint to rerun the same command (the finished cells are kept, the stopped one resumes)."""
    from torchrl_irl.trainers import GracefulStop

    try:
        return fn()
    except GracefulStop as stop:
        logging.getLogger("benchmarks").warning(
            "stopped: %s. Rerun the same benchmark command to continue (finished cells are kept).", stop
        )
        raise SystemExit(0) from None


def raw_gym_steps_per_s(env_id: str, steps: int = 3000) -> tuple[float, float]:
    """Random-action gymnasium stepping (wall, CPU), the yardstick of the machine's load.

    Needs only gymnasium: benchmarks/imitation_gail.py calls it inside imitation's own venv.
    """
    import gymnasium as gym

    env = gym.make(env_id)
    env.reset(seed=0)
    env.action_space.seed(0)
    t, c = time.perf_counter(), time.process_time()
    for _ in range(steps):
        _, _, term, trunc, _ = env.step(env.action_space.sample())
        if term or trunc:
            env.reset()
    return steps / (time.perf_counter() - t), steps / (time.process_time() - c)


def seed_mean_curve(summaries: list[dict]) -> list[list[float]]:
    """Mean expert-normalised evaluation score over seeds at each evaluation step they share."""
    by_step: dict[int, list[float]] = {}
    for s in summaries:
        for frames, _, score in s["eval_curve"]:
            by_step.setdefault(int(frames), []).append(score)
    return [[f, sum(v) / len(v)] for f, v in sorted(by_step.items()) if len(v) == len(summaries)]


def score_axes(ax, title: str, *, xlabel: str = "env steps", ylabel: str = "expert-normalised score") -> None:
    """The learning-curve axes of the benchmarks: the expert (1.0) and the 0.9 target as grey lines, labels, legend."""
    ax.axhline(1.0, color="grey", lw=0.8, ls="--")
    ax.axhline(0.9, color="grey", lw=0.5, ls=":")
    ax.set_title(title)
    ax.set_xlabel(xlabel)
    ax.set_ylabel(ylabel)
    ax.legend(fontsize=7)


def policy_update(kind: str, actor, critic, hparams: dict, *, generator: torch.Generator):
    """The recipes' PPO or TRPO update (:func:`torchrl_irl.trainers.builders.make_policy_update`) from a benchmark's
    flat hyper-parameters: each typed group takes the keys it has, the others keep the recipes' defaults."""
    import dataclasses

    from torchrl_irl.config import PolicyConfig, PPOConfig, TRPOConfig
    from torchrl_irl.trainers.builders import make_policy_update

    def typed(cls, **extra):
        names = {f.name for f in dataclasses.fields(cls)}
        return cls(**{k: v for k, v in hparams.items() if k in names}, **extra)

    return make_policy_update(
        typed(PolicyConfig, optimizer=kind), typed(PPOConfig), typed(TRPOConfig), actor, critic, generator=generator
    )
