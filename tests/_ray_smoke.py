"""Run in a fresh interpreter by tests/test_distributed.py: the Ray batch contract, then a GAIL smoke through Ray.

``python -m tests._ray_smoke LOG_DIR``, started without Ray's loopback switch (``RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER``)
and with Ray imported first: the library sets the switch itself (``torchrl_irl.distributed.pin_ray_to_loopback``),
and every Ray server and connection stays on 127.0.0.1. Prints one JSON line with the results.
"""

from __future__ import annotations

import json
import sys

import ray

from tests._collector_contract import ENV, OBS_NORM, make_test_actor, run_contract
from tests.recipes._adversarial import TINY
from tests.recipes.conftest import load_recipe
from torchrl_irl.distributed import init_ray, make_torchrl_collector


def main(log_dir: str) -> None:
    assert init_ray(None, num_cpus=2)  # one local instance for both parts (the collectors do not own it)
    actor = make_test_actor(0)
    collector = make_torchrl_collector(
        "ray", ENV, actor, obs_norm=OBS_NORM, num_envs=2, frames_per_batch=64, total_frames=256, seed=0, num_workers=2
    )
    batches = run_contract(collector, actor, num_envs=2, steps=32)
    summary = load_recipe("gail").main(
        [
            *TINY,
            "discriminator_hidden_sizes=[16,16]",
            "policy_optimizer=ppo",
            "collector=ray",
            "num_workers=2",
            "total_frames=512",
            f"log_dir={log_dir}",
        ]
    )
    node_ip = ray.util.get_node_ip_address()
    ray.shutdown()
    print(json.dumps({"contract_batches": batches, "env_steps": summary["env_steps"], "node_ip": node_ip}))


if __name__ == "__main__":
    main(sys.argv[1])
