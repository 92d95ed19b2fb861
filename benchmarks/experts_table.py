"""Table of the shipped experts, read from their metadata (docs/algorithms/experts.md shows it).

python benchmarks/experts_table.py      # writes benchmarks/results/experts.md
"""

from __future__ import annotations

import json

from _common import RESULTS, commit, stamp, write_result

from torchrl_irl.data import available_experts, load_metadata

FLOORS = {
    "Pendulum-v1": -200,
    "CartPole-v1": 500,
    "HalfCheetah-v5": 4000,
    "Hopper-v5": 3000,
    "dm_control/cheetah-run": 400,
    "InvertedPendulum-v5": 950,
}


def main() -> None:
    rows, raw = [], []
    for env_id in available_experts():
        m = load_metadata(env_id)
        raw.append({"env": env_id, "floor": FLOORS.get(env_id), "metadata": m})
        floor = FLOORS.get(env_id)
        ok = "" if floor is None else ("yes" if m["expert_return_mean"] >= floor else "**no**")
        rows.append(
            f"| {env_id} | {m['algo']} | {m['frames']:,} | {m['expert_return_mean']:.1f} ± {m['expert_return_std']:.1f} (n={m['expert_eval_episodes']}) "
            f"| {m['random_return_mean']:.1f} | {floor if floor is not None else '-'} | {ok} | {m['demo_episodes']} "
            f"| {m['wall_time_s'] / 60:.0f} min | `{m['command']}` |"
        )
    text = "\n".join(
        [
            "| env | algo | frames | expert return (deterministic episodes) | random return | floor | meets floor | demo episodes | train time | command |",
            "|---|---|---|---|---|---|---|---|---|---|",
            *rows,
            "",
            "Rendered from each expert's `assets/experts/<env-id>/metadata.json` (its evaluation when "
            "`recipes/expert/train.py` exported it, with the library versions; raw: `experts_raw.json`) at "
            f"{stamp()}.",
        ]
    )
    print(text)  # noqa: T201
    write_result("experts.md", text + "\n")
    # The raw numbers are each expert's metadata.json (written by recipes/expert/train.py when it trained and
    # evaluated the expert: command, library versions, returns); gathered here with the commit that rendered them.
    raw_file = RESULTS / "experts_raw.json"
    raw_file.write_text(json.dumps({"rendered_at_commit": commit(), "experts": raw}, indent=1) + "\n")


if __name__ == "__main__":
    main()
