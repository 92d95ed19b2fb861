"""GPU learner benchmark, one short prepared run for a machine with a CUDA GPU (< 5 min on an H100, warm-up included).

    python benchmarks/gpu.py                        # cuda and cpu in the same run -> benchmarks/results/gpu_raw.json
    python benchmarks/gpu.py --devices cpu --iterations 1 --grid 64 --out /tmp/gpu_check.json   # a CPU dry run

(a) GAIL-PPO on HalfCheetah-v5 with the hyper-parameters of ``benchmarks/throughput.py``'s GAIL-PPO rows
(``HPARAMS``: 8 envs, 2048 frames per batch, 10 PPO epochs of 64-transition minibatches, 2 discriminator
updates of 1024 per side), the lean collector (envs on the CPU, the policy on the device), every learner part on
the device: median seconds per stage over ``--iterations`` iterations after one warm-up, and env steps/s.
(b) One MaxEnt IRL gradient iteration (soft value iteration + visitation DP, horizon 100, causal, float64 and
float32) on a 256×256 objectworld, as ``benchmarks/tabular_maxent.py``'s timing rows, with the MDP on the device.

Each device runs in the same process and the same run; the raw JSON names the commit, the card
(``torch.cuda.get_device_name``), the torch version and the load. Asking for ``cuda`` where CUDA is not available
fails at once, before any work.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import sys
import time
from datetime import datetime, timezone
from pathlib import Path

import torch

from torchrl_irl.devices import resolve_device, to_device

ARGS = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
ARGS.add_argument("--devices", default="cuda,cpu", help="comma-separated, each as the recipes' device= (cuda,cpu)")
ARGS.add_argument("--env", default="HalfCheetah-v5")
ARGS.add_argument("--iterations", type=int, default=5, help="timed GAIL-PPO iterations per device (after 1 warm-up)")
ARGS.add_argument("--grid", type=int, default=256, help="objectworld side of the MaxEnt iteration")
ARGS.add_argument("--threads", type=int, default=1, help="torch CPU threads (default 1, as the recipes)")
ARGS.add_argument("--out", type=Path, default=None, help="raw JSON (default benchmarks/results/gpu_raw.json)")

if __name__ == "__main__":  # a missing GPU is reported before the heavy imports below
    _ARGS = ARGS.parse_args()
    _DEVICES = [resolve_device(d.strip(), key="--devices") for d in _ARGS.devices.split(",")]

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _common import RESULTS, commit, machine, policy_update  # noqa: E402
from tabular_maxent import HORIZON  # noqa: E402
from throughput import HPARAMS, _Cfg, _demos  # noqa: E402

from torchrl_irl.envs import NORM_KEY, ObsNormStats, make_env  # noqa: E402
from torchrl_irl.networks import make_actor, make_value  # noqa: E402
from torchrl_irl.objectives.gail import GAILDiscriminatorLoss  # noqa: E402
from torchrl_irl.rewards.networks import make_discriminator  # noqa: E402
from torchrl_irl.rewards.transform import LearnedReward  # noqa: E402
from torchrl_irl.tabular import maxent_gradient, objectworld  # noqa: E402
from torchrl_irl.trainers.adversarial import STAGES, AdversarialTrainer  # noqa: E402
from torchrl_irl.trainers.base import TrainerHooks  # noqa: E402
from torchrl_irl.trainers.builders import build_collector  # noqa: E402
from torchrl_irl.trainers.updates import DiscriminatorUpdate  # noqa: E402


def _sync(device: torch.device) -> None:
    if device.type == "cuda":
        torch.cuda.synchronize(device)


def gail_ppo(device: torch.device, env_id: str, iterations: int, seed: int = 0) -> dict:
    """Median wall seconds per stage of ``iterations`` GAIL-PPO iterations (after one warm-up) on ``device``."""
    from torchrl.objectives.value import GAE

    torch.manual_seed(seed)
    cfg = _Cfg(HPARAMS, ppo_fast_path=True, ppo_compile=False)
    probe = make_env(env_id)
    demos = _demos(env_id, probe)
    obs_norm = ObsNormStats.from_observations(demos["observation"])
    obs_norm.apply(demos)
    demos = to_device(demos, device)
    obs_dim, spec = probe.observation_spec["observation"].shape[-1], probe.action_spec_unbatched
    actor = make_actor(
        spec, obs_dim, hidden_sizes=cfg.hidden_sizes, activation="tanh", in_key=NORM_KEY, state_dependent_scale=False
    )
    actor = to_device(actor, device)
    critic = to_device(make_value(obs_dim, hidden_sizes=cfg.hidden_sizes, in_key=NORM_KEY), device)
    disc = to_device(make_discriminator(obs_dim, spec.shape[-1], observation_key=NORM_KEY), device)
    disc_loss = to_device(
        GAILDiscriminatorLoss(
            disc,
            expert_batch_size=cfg.discriminator_batch_size,
            agent_batch_size=cfg.discriminator_batch_size,
            generator=torch.Generator().manual_seed(seed + 1),
        ),
        device,
    )
    update, _ = policy_update("ppo", actor, critic, cfg, generator=torch.Generator().manual_seed(seed + 2))
    collector = build_collector(
        "lean",
        env_id,
        actor,
        obs_norm=obs_norm,
        num_envs=cfg.num_envs,
        frames_per_batch=cfg.frames_per_batch,
        total_frames=(iterations + 1) * cfg.frames_per_batch,
        seed=seed,
        device=device,
    )
    trainer = AdversarialTrainer(
        collector,
        reward_update=DiscriminatorUpdate(
            disc_loss, torch.optim.Adam(disc.parameters(), lr=3e-4), expert=demos, num_updates=2
        ),
        reward_transform=to_device(LearnedReward(disc, form="gail", normalize="standard"), device),
        value_estimator=to_device(GAE(gamma=0.99, lmbda=0.95, value_network=critic, average_gae=False), device),
        policy_update=update,
        allow_variable_horizon=True,
        device=device,
        hooks=TrainerHooks(progress=False),
    )
    stages, rows = STAGES[:5], []

    def record(batch, metrics):
        _sync(device)  # the metrics already read scalars back; this closes the iteration for the next timer
        if trainer.state.batches > 1:  # the first iteration is the warm-up (CUDA context, kernels, allocator)
            rows.append({s: trainer.timer.last[s] for s in stages})

    trainer.on_batch = record
    trainer.train()
    collector.shutdown()
    wall = {s: statistics.median(r[s] for r in rows) for s in stages}
    return {"wall_s": wall, "env_steps_per_s": cfg.frames_per_batch / sum(wall.values()), "iterations": len(rows)}


def maxent_iteration(device: torch.device, grid: int, repeats: int = 3) -> dict:
    """Median wall seconds of one MaxEnt gradient iteration (causal, horizon 100) on ``device``, f64 and f32."""
    mdp = objectworld(grid, horizon=HORIZON, seed=0)
    theta = 0.1 * torch.randn(mdp.feature_dim, generator=torch.Generator().manual_seed(0), dtype=torch.float64)
    reward, demo = mdp.features @ theta, torch.full((mdp.num_states,), HORIZON / mdp.num_states, dtype=torch.float64)
    out = {"grid": grid, "states": mdp.num_states}
    for dtype in (torch.float64, torch.float32):
        m = mdp.to(dtype, device=device)
        r, d, ws = reward.to(device, dtype), demo.to(device, dtype), {}
        maxent_gradient(m, r, d, variant="causal", workspace=ws)  # warm-up
        walls = []
        for _ in range(repeats):
            _sync(device)
            t0 = time.perf_counter()
            maxent_gradient(m, r, d, variant="causal", workspace=ws)
            _sync(device)
            walls.append(time.perf_counter() - t0)
        out["causal_f64" if dtype == torch.float64 else "causal_f32"] = statistics.median(walls)
    return out


def main(args: argparse.Namespace, devices: list[torch.device]) -> None:
    torch.set_num_threads(args.threads)
    results = []
    for device in devices:
        row = {"device": str(device)}
        if device.type == "cuda":
            row["card"] = torch.cuda.get_device_name(device)
        t0 = time.perf_counter()
        row["gail_ppo"] = gail_ppo(device, args.env, args.iterations)
        row["maxent"] = maxent_iteration(device, args.grid)
        row["seconds"] = time.perf_counter() - t0
        print(json.dumps(row), flush=True)
        results.append(row)
    raw = {
        "benchmark": "gpu",
        "command": "python benchmarks/gpu.py " + " ".join(sys.argv[1:]),
        "commit": commit(),
        "machine": machine(),
        "torch": torch.__version__,
        "cuda": torch.version.cuda,
        "cards": sorted({r["card"] for r in results if "card" in r}),
        "load_average": os.getloadavg(),
        "date": datetime.now(timezone.utc).isoformat(timespec="seconds"),
        "env": args.env,
        "hparams": {k: list(v) if isinstance(v, tuple) else v for k, v in HPARAMS.items()},
        "maxent_horizon": HORIZON,
        "results": results,
    }
    out = args.out or RESULTS / "gpu_raw.json"
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(raw, indent=1) + "\n")
    print(f"wrote {out}")


if __name__ == "__main__":
    main(_ARGS, _DEVICES)
