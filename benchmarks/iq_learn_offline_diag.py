"""Where offline IQ-Learn on Pendulum-v1 goes wrong: the actor's action error and the Q gap, on the demonstration's
own states and on the states of demonstrations it never saw.

    python benchmarks/iq_learn_offline_diag.py                         # 1 demo, seed 0, 3000 gradient steps
    python benchmarks/iq_learn_offline_diag.py bc_coef=10              # any recipe override
    python benchmarks/iq_learn_offline_diag.py "hidden_sizes=[256,256]"

Trains ``recipes/iq_learn`` offline (``num_demos=1 batch_size=128``, plus the overrides given), rebuilds its
Q-network and actor from the final checkpoint, and prints one JSON line: the final score, and for the training
demonstration's states and for the states of the shipped demonstrations 2-10, the mean ``|π(s) − a_E|`` of the
deterministic action, the fraction of states where it exceeds 0.5 (Pendulum's action range is [−2, 2]), mean
``Q(s, a_E)`` and ``Q(s, π(s))`` and the fraction of states where ``Q(s, π(s)) > Q(s, a_E)``.
"""

from __future__ import annotations

import json
import sys
import tempfile
from pathlib import Path

import torch
from _common import ROOT, load_recipe
from tensordict import TensorDictBase
from tensordict.nn import InteractionType, set_interaction_type

sys.path.insert(0, str(ROOT))
from tests.recipes._adversarial import read_component  # noqa: E402 - the checkpoint reader the recipe tests use
from torchrl_irl.data import load_demo_source, select_episodes  # noqa: E402
from torchrl_irl.rewards.artefact import build_reward_network, read_reward  # noqa: E402

BASE = ["env=Pendulum-v1", "num_demos=1", "batch_size=128", "eval_interval=100000", "checkpoint_interval=100000"]


def _stats(net, td: TensorDictBase, tag: str) -> dict[str, float]:
    td = td.select("observation", "action").clone()
    with torch.no_grad(), set_interaction_type(InteractionType.DETERMINISTIC):
        a_pi = net.actor(td.select("observation").clone())["action"]
        q_expert = net.qvalue(td.clone())["state_action_value"].reshape(-1)
        mine = td.clone()
        mine["action"] = a_pi
        q_actor = net.qvalue(mine)["state_action_value"].reshape(-1)
    err = (a_pi - td["action"]).abs().reshape(-1)
    return {
        f"{tag}/action_abs_err": round(float(err.mean()), 3),
        f"{tag}/frac_err_gt_0.5": round(float((err > 0.5).float().mean()), 3),
        f"{tag}/Q_expert": round(float(q_expert.mean()), 2),
        f"{tag}/Q_actor": round(float(q_actor.mean()), 2),
        f"{tag}/frac_Q_actor_gt_Q_expert": round(float((q_actor > q_expert).float().mean()), 3),
    }


def main(argv: list[str]) -> int:
    with tempfile.TemporaryDirectory() as tmp:
        summary = load_recipe("iq_learn").main([*BASE, *argv, "progress=false", f"log_dir={tmp}", "run_name=diag"])
        run = Path(tmp) / "diag"
        spec, _ = read_reward(run)
        net = build_reward_network(spec["network"])
        params = read_component(run, "loss")
        for prefix, module in (("qvalue_network_params.", net.qvalue), ("actor_network_params.", net.actor)):
            module.load_state_dict(
                {k[len(prefix) :]: torch.as_tensor(v) for k, v in params.items() if k.startswith(prefix)}
            )
    demos, _ = load_demo_source("Pendulum-v1")
    seen = select_episodes(demos, 1)
    unseen = select_episodes(demos, 10)[seen.shape[0] :]
    out = {"overrides": argv, "normalized_score": summary["normalized_score"]}
    out |= _stats(net, seen, "train_demo") | _stats(net, unseen, "unseen_demo_states")
    sys.stdout.write(json.dumps(out) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main(sys.argv[1:]))
