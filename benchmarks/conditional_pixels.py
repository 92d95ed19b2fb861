"""Command-conditioned imitation from pixels beside the state: success rate per command, 3 seeds.

    python benchmarks/conditional_pixels.py                  # seeds 0 1 2, the three cells below
    python benchmarks/conditional_pixels.py --render         # the table and the frames again, from the raw JSON

Three cells of ``recipes/conditional`` (BC on the scripted expert's demos, balanced commands, 100 fresh episodes per
command): (a) ``observation=state policy=branched``, (b) ``observation=pixels policy=branched`` (the conv encoder
shared by the per-command heads), (c) ``observation=pixels policy=unconditioned`` (one head, no command). The recipe's
defaults otherwise, one torch thread. Runs one at a time; the raw JSON (every summary, commit, machine, ``uptime``
at the start and the end, the command) is rewritten after each run, so an interrupted benchmark keeps its runs.

Writes ``benchmarks/results/conditional_pixels.md`` (the table; ``benchmarks/update_docs.py`` pastes it into
``docs/algorithms/conditional.md``), ``conditional_pixels_raw.json`` and ``conditional_pixels_frames.png`` (what the
pixel policy sees: one demo episode per command).
"""

from __future__ import annotations

import argparse
import json
import tempfile
from collections import defaultdict

import torch
from _common import (
    _START_COMMIT,
    RESULTS,
    commit,
    load_average,
    load_recipe,
    machine,
    mean_std,
    uptime,
    write_result,
)

from torchrl_irl.config import load

RAW = RESULTS / "conditional_pixels_raw.json"
CELLS = {  # name -> recipe overrides
    "state, branched": ["observation=state", "policy=branched"],
    "pixels, branched": ["observation=pixels", "policy=branched"],
    "pixels, unconditioned": ["observation=pixels", "policy=unconditioned"],
}
TARGET_GAP = 0.1  # the branched pixel policy's mean success within this of the state-based one


def render(raw: dict) -> str:
    """The results table (``conditional_pixels.md``) from the raw JSON."""
    rows, means = [], {}
    for name in CELLS:
        runs = [r for r in raw["runs"] if r["cell"] == name]
        if not runs:
            continue
        per_cmd: dict[str, list[float]] = defaultdict(list)
        for r in runs:
            for c, v in r["success_per_command"].items():
                per_cmd[c].append(v)
        mean = [r["success_mean"] for r in runs]
        means[name] = sum(mean) / len(mean)
        per_seed = ", ".join(f"{r['seed']}: {r['success_mean']:.2f}" for r in runs)
        wall = sum(r["wall_time_s"] for r in runs) / len(runs)
        cells = " | ".join(mean_std(per_cmd[c]) for c in ("A", "B", "C"))
        rows.append(f"| {name} | {cells} | {mean_std(mean)} ({per_seed}) | {wall:.0f} s | {len(runs)} |")
    verdict = ""
    if "state, branched" in means and "pixels, branched" in means:
        gap = means["state, branched"] - means["pixels, branched"]
        met = "met" if gap <= TARGET_GAP else "not met"
        verdict = (
            f"Gap, state minus pixels (branched, mean over commands and seeds): {gap:.2f}; target ≤ {TARGET_GAP}: "
            f"{met}.\n\n"
        )
    px = raw["pixels"]
    return (
        "### Command-conditioned imitation from pixels: success rate per command (mean ± std over seeds)\n\n"
        "| observation, policy | go to A | go to B | go to C | mean (per seed) | wall per run | seeds |\n"
        "|---|---|---|---|---|---|---|\n"
        + "\n".join(rows)
        + "\n\n"
        + verdict
        + f"Pixels: {px['frame_stack']} frames of "
        f"{px['image_size']}×{px['image_size']} (2 channels each: goals, point mass), the state removed from what "
        f"the policy sees; encoder: 3×3 stride-2 convolutions {px['conv_channels']}, then {px['feature_dim']} "
        "features shared by the heads. Same demos, budget and evaluation episodes in every cell. "
        "![frames](conditional_pixels_frames.png)\n\n"
        f"commit `{raw['commit']}`"
        + (
            f" (HEAD at the end: `{raw['commit_at_end']}`)"
            if raw.get("commit_at_end", raw["commit"]) != raw["commit"]
            else ""
        )
        + f", machine: {raw['machine']}; load (`uptime`) at the start: {load_average(raw['uptime_start'])}, at the end: "
        f"{load_average(raw.get('uptime_end', 'n/a (partial)'))}.\n"
        f"Command: `{raw['command']}`\n"
    )


def frames_png(pixels: dict, path) -> None:
    """One demo episode per command, every few steps, as the pixel policy sees the newest frame."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from torchrl_irl.conditional import COMMAND_NAMES, PixelObservation, collect_command_demos, make_scripted_expert

    px = PixelObservation(pixels["image_size"], pixels["frame_stack"])
    demos = collect_command_demos(make_scripted_expert(), 3, seed=10_000, pixels=px)
    cols = 5
    fig, axes = plt.subplots(3, cols, figsize=(1.6 * cols, 1.8 * 3))
    for c in range(3):
        ep = demos[demos["episode"] == c]
        steps = torch.linspace(0, ep.shape[0] - 1, cols).round().long().tolist()
        for ax, t in zip(axes[c], steps, strict=True):
            frame = ep["pixels"][t, -2:]  # the newest frame: goals, point mass
            rgb = torch.stack([frame[1], frame[1].maximum(0.5 * frame[0]), 0.8 * frame[0]], -1).clamp(0, 1)
            ax.imshow(rgb.numpy(), interpolation="nearest")
            ax.set_xticks([])
            ax.set_yticks([])
            ax.set_title(f"go to {COMMAND_NAMES[c]}, t={t}", fontsize=7)
    fig.suptitle(
        f"what the pixel policy sees ({px.image_size}×{px.image_size}, newest of {px.frame_stack} frames)", fontsize=8
    )
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--seeds", nargs="+", type=int, default=[0, 1, 2])
    p.add_argument("--cells", nargs="+", default=list(CELLS), choices=list(CELLS))
    p.add_argument("--render", action="store_true", help="rewrite the table and frames from the raw JSON")
    p.add_argument("extra", nargs="*", help="overrides passed to every run (key=value)")
    args = p.parse_args()
    if args.render:
        raw = json.loads(RAW.read_text())
    else:
        torch.set_num_threads(1)
        recipe = load_recipe("conditional")
        cfg = load(recipe.Config, [])
        pixels = {"image_size": cfg.task.image_size, "frame_stack": cfg.task.frame_stack}
        pixels.update(conv_channels=cfg.policy.conv_channels, feature_dim=cfg.policy.feature_dim)
        cmd = f"python benchmarks/conditional_pixels.py --seeds {' '.join(map(str, args.seeds))}"
        cmd += "".join(f" {e}" for e in args.extra)
        raw = {"commit": _START_COMMIT, "machine": machine(), "uptime_start": uptime(), "command": cmd}
        raw.update(pixels=pixels, runs=[])
        for seed in args.seeds:
            for name in args.cells:
                with tempfile.TemporaryDirectory() as tmp:
                    argv = [*CELLS[name], f"seed={seed}", "num_threads=1", "progress=false", f"log_dir={tmp}"]
                    summary = recipe.main([*argv, *args.extra])
                summary.update(cell=name, overrides=[*CELLS[name], *args.extra])
                raw["runs"].append(summary)
                RAW.write_text(json.dumps(raw, indent=1, default=float))
        raw.update(uptime_end=uptime(), commit_at_end=commit())
        RAW.write_text(json.dumps(raw, indent=1, default=float))
    frames_png(raw["pixels"], RESULTS / "conditional_pixels_frames.png")
    text = render(raw)
    print(text)  # noqa: T201 - benchmarks report on stdout
    write_result("conditional_pixels.md", text)


if __name__ == "__main__":
    main()
