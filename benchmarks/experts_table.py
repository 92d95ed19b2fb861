"""Table of the shipped experts, read from their metadata (docs/algorithms/experts.md shows it).

    python benchmarks/experts_table.py                  # writes <root>/experts.md and experts_raw.json
    python benchmarks/experts_table.py --judge-shipped  # first (re)judge each shipped expert's metadata
    python benchmarks/experts_table.py --judge-shipped --curve-from Walker2d-v5=~/runs/expert-walker2d

Each row: how the expert was made (command, env steps, train time) and how good it is: its deterministic return,
whether its evaluation curve had flattened (``torchrl_irl.expert_quality``: judged from the curve its metadata
records; "unknown" where none is recorded) and its return beside a published reference (the reference's source in
the footnote). ``--judge-shipped`` writes those judgement fields into each shipped ``metadata.json`` from what the
metadata itself records (never a curve it lacks) and refreshes the folder's ``integrity.json``; ``--curve-from
ENV=RUN_DIR`` gives an expert exported without its curve the one its training run logged (``eval/return`` in the
run's TensorBoard events, up to the exported frame count).
"""

from __future__ import annotations

import argparse
import json
import logging
from pathlib import Path

from _common import add_root_argument, commit, results_root, stamp, write_result

from torchrl_irl.data import available_experts, load_expert_demos, load_metadata, terminated_episode_lengths
from torchrl_irl.data.experts import DEMOS_DIR, expert_dir, shipped_assets_dir
from torchrl_irl.data.keys import METADATA_FILE
from torchrl_irl.expert_quality import FAR_BELOW, judge_expert
from torchrl_irl.integrity import write_manifest
from torchrl_irl.trainers.expert import eval_curve_from_events
from torchrl_irl.trainers.rundir import reproducing_command

FLOORS = {
    "Pendulum-v1": -200,
    "CartPole-v1": 500,
    "HalfCheetah-v5": 4000,
    "Hopper-v5": 3000,
    "dm_control/cheetah-run": 400,
    "InvertedPendulum-v5": 950,
    "Walker2d-v5": 4000,
    "Ant-v5": 3000,
    "dm_control/ball_in_cup-catch": 900,
    "Reacher-v5": -3.75,  # gymnasium's registered reward_threshold
}


def judge_shipped(runs: dict[str, str] | None = None) -> list[str]:
    """Write the judgement fields into every shipped expert's metadata from its own record (or, for ``runs``'
    envs, the curve its training run logged); refresh its manifest."""
    root = shipped_assets_dir()
    changed = []
    for env_id in available_experts(root):
        folder = expert_dir(env_id, root)
        meta = json.loads((folder / METADATA_FILE).read_text())
        curve = meta.get("eval_curve")
        if env_id in (runs or {}):
            logged = eval_curve_from_events(Path(runs[env_id]).expanduser())
            curve = [row for row in logged if row[0] <= int(meta["frames"])]  # evaluations of what was exported
            if not curve:
                raise SystemExit(f"--curve-from {env_id}={runs[env_id]}: no eval/return events up to {meta['frames']}.")
        judged = {
            "eval_curve": curve,
            **judge_expert(env_id, meta["expert_return_mean"], meta["random_return_mean"], curve),
        }
        if all(meta.get(k) == v for k, v in judged.items()):
            continue
        meta.update(judged)
        (folder / METADATA_FILE).write_text(json.dumps(meta, indent=2) + "\n")
        write_manifest(folder, ignore=(DEMOS_DIR,))
        changed.append(env_id)
    return changed


def _flat(m: dict) -> str:
    c = m.get("convergence")
    if c is None:
        return "not judged"
    if c["flattened"] is None:
        return f"unknown ({c['reason']})"
    return ("yes" if c["flattened"] else "**no**") + f" ({c['reason']})"


def _reference(m: dict, notes: list[str]) -> str:
    r = m.get("reference")
    if r is None:
        return "—"
    if r["source"] not in notes:
        notes.append(r["source"])
    mark = f"[{notes.index(r['source']) + 1}]"
    frac = "—" if r["fraction"] is None else f"{r['fraction']:.2f}" + (" (**far below**)" if r["far_below"] else "")
    steps = f", {r['steps']:,} steps" if r["steps"] else ""
    return f"{r['return_mean']:g} ({r['algo']}, {r['measured_on']}{steps}) {mark}: {frac}"


def _demos(env_id: str, m: dict) -> str:
    """Demo episodes, and those that end in a termination (recorded at export; read from the demos for an expert
    exported before that was recorded)."""
    falls = m.get("demo_terminated_lengths")
    if falls is None:
        falls = terminated_episode_lengths(load_expert_demos(env_id, root=shipped_assets_dir())).tolist()
    if not falls:
        return f"{m['demo_episodes']}"
    steps = f"{min(falls)}-{max(falls)}" if len(falls) > 1 else f"{falls[0]}"
    return f"{m['demo_episodes']} ({len(falls)} terminate{'s' if len(falls) == 1 else ''}, after {steps} steps)"


def main(argv: list[str] | None = None) -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--judge-shipped", action="store_true", help="first write the judgement into shipped metadata")
    p.add_argument(
        "--curve-from", nargs="*", default=[], metavar="ENV=RUN_DIR", help="with --judge-shipped: a run's logged curve"
    )
    add_root_argument(p)
    args = p.parse_args(argv)
    runs = dict(item.split("=", 1) for item in args.curve_from)
    if runs and not args.judge_shipped:
        p.error("--curve-from needs --judge-shipped")
    if args.judge_shipped:
        logging.warning("judged: %s", judge_shipped(runs) or "nothing changed")
    root = results_root(args.root)
    rows, raw, notes = [], [], []
    for env_id in available_experts(shipped_assets_dir()):
        m = load_metadata(env_id, shipped_assets_dir())
        raw.append({"env": env_id, "floor": FLOORS.get(env_id), "metadata": m})
        floor = FLOORS.get(env_id)
        ok = "" if floor is None else ("yes" if m["expert_return_mean"] >= floor else "**no**")
        rows.append(
            f"| {env_id} | {m['algo']} | {m['frames']:,} | {m['expert_return_mean']:.1f} ± {m['expert_return_std']:.1f} "
            f"(n={m['expert_eval_episodes']}) | {m['random_return_mean']:.1f} | {floor if floor is not None else '-'} "
            f"| {ok} | {_flat(m)} | {_reference(m, notes)} | {_demos(env_id, m)} | {m['wall_time_s'] / 60:.0f} min "
            f"| `{reproducing_command(m['command'])}` |"
        )
    text = "\n".join(
        [
            "| env | algo | frames | expert return (deterministic episodes) | random return | floor | meets floor "
            "| evaluation curve flattened | published reference: expert's fraction of it (from random) "
            "| demo episodes (terminating ones) | train time | command |",
            "|---|---|---|---|---|---|---|---|---|---|---|---|",
            *rows,
            "",
            "Flattened: `torchrl_irl.expert_quality` (the last 3 evaluations within 0.05 of the best and no new best by "
            "more than 0.05, returns rescaled from random 0 to best 1), judged from the evaluation curve the metadata "
            f"records; unknown where it records none. Far below: under {FAR_BELOW:g} of the reference. References:",
            "",
            *[f"{i + 1}. {source}" for i, source in enumerate(notes)],
            "",
            "Rendered from each expert's `assets/experts/<env-id>/metadata.json` (its evaluation when "
            "`recipes/expert/train.py` exported it, with the library versions; raw: `experts_raw.json`) at "
            f"{stamp()}.",
        ]
    )
    print(text)  # noqa: T201
    write_result("experts.md", text + "\n", root)
    # The raw numbers are each expert's metadata.json (written by recipes/expert/train.py when it trained and
    # evaluated the expert: command, library versions, returns); gathered here with the commit that rendered them.
    write_result(
        "experts_raw.json", json.dumps({"rendered_at_commit": commit(), "experts": raw}, indent=1) + "\n", root
    )


if __name__ == "__main__":
    main()
