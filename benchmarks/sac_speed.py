"""SAC updates per CPU-second: Stable-Baselines3's SAC, the expert recipe's TorchRL ``SACLoss`` step, and the
written-out step (:class:`~torchrl_irl.trainers.backprop_sac.WrittenOutSAC`), side by side.

    python benchmarks/sac_speed.py --repeats 3 --updates 1000

HalfCheetah-v5 shapes (observation 17, action 6), 256×256 MLPs, batch 256, one update per env step after
``learning_starts`` random steps, one thread. Each run is a fresh process; the four implementations alternate in
rotating order within each repeat, and ``uptime`` is recorded before and after every run: the CPU is shared, and
only what ran in the same window is compared (the per-repeat ratios are the headline). The timed span starts at the
first update and ends after the last, so it holds ``--updates`` updates and as many env steps and policy calls.

* **SB3**: ``stable_baselines3.SAC("MlpPolicy")`` with ``net_arch=[256, 256]`` (its SAC default), ``batch_size=256``,
  ``train_freq=1``, ``gradient_steps=1``, learned entropy coefficient, ``tau=0.005``, ``lr=3e-4``. It runs in its
  own venv (``--sb3-python``, default ``~/venv-sb3``), built here if missing: a venv whose ``.pth`` file points at
  this interpreter's site-packages (the same torch build, gymnasium and MuJoCo on both sides: only the SAC code
  differs, and no CUDA-enabled torch is downloaded), with ``stable-baselines3`` installed into it without
  dependencies.
* **SACLoss**, **fast** and **fast-relu**: the expert recipe's loop (``recipes/expert/train.py``: TorchRL
  ``Collector`` from ``make_rollout_collector(..., actions_only=True)`` with ``--updates`` frames per batch (the
  recipe's default is 1000), ``LazyTensorStorage`` replay, ``SACLoss(num_qvalue_nets=2, loss_function="l2")`` +
  ``Adam`` + ``SoftUpdate``, each update ``SACStep.sample_step(replay)`` as ``SACTrainer`` calls it), stepped by
  ``SACLoss`` or by ``WrittenOutSAC`` (``sac_fast_path``). Its critics are ``make_qvalue``'s (TorchRL's ``MLP``
  default, tanh), its actor ReLU; SB3's are all ReLU. Same shapes, same FLOPs. **fast-relu** is the written-out
  step with ``make_qvalue(activation="relu")`` critics: SB3's networks exactly.

The matmul limit: a 256×256×256 fp32 matmul on one thread (GFLOP/s by process time), measured in each repeat; the
FLOPs of one update are counted from the shapes (:func:`flops_per_update`). Writes
``benchmarks/results/sac_speed_raw.json`` (every run, its load, the commit and machine) and ``sac_speed.md``.
"""

from __future__ import annotations

import argparse
import json
import logging
import os
import statistics
import subprocess
import sys
import sysconfig
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
SB3_VERSION = "2.9.2"
OBS, ACT, HIDDEN, BATCH = 17, 6, (256, 256), 256
IMPLS = ("sb3", "sacloss", "fast", "fast-relu")
RATIOS = ("fast/sb3", "fast-relu/sb3", "fast/sacloss", "sacloss/sb3")
logger = logging.getLogger("benchmarks.sac_speed")


def uptime() -> str:
    return subprocess.run(["uptime"], capture_output=True, text=True, check=False).stdout.strip()


def flops_per_update(obs: int = OBS, act: int = ACT, hidden: tuple[int, ...] = HIDDEN, batch: int = BATCH) -> int:
    """Matmul FLOPs of one SAC update (two critics, the actor loss through them, the TD target from target critics).

    Forward: the actor on ``B`` current and ``B`` next states, the two target critics on ``B`` rows, the two critics
    on ``B`` replay rows and ``B`` policy rows. Backward: the critics' weight gradients on the replay rows and their
    input gradients on both (the policy rows' down to the action), the actor's weight gradients and input gradients
    above its first layer. Elementwise work is not counted.
    """

    def layer_flops(rows: int, dims: list[int], skip_first: bool = False) -> int:
        pairs = list(zip(dims[:-1], dims[1:], strict=True))[1 if skip_first else 0 :]
        return sum(2 * rows * i * o for i, o in pairs)

    actor = [obs, *hidden, 2 * act]
    critic = [obs + act, *hidden, 1]
    b = batch
    forward = layer_flops(2 * b, actor) + 2 * layer_flops(b, critic) + 2 * layer_flops(2 * b, critic)
    critic_back = 2 * (layer_flops(b, critic) + layer_flops(2 * b, critic, skip_first=True) + 2 * b * act * hidden[0])
    actor_back = layer_flops(b, actor) + layer_flops(b, actor, skip_first=True)
    return forward + critic_back + actor_back


# ---------------------------------------------------------------------------------------------------------------
# workers (one per process)
# ---------------------------------------------------------------------------------------------------------------


def worker_matmul(seconds: float = 2.0) -> dict:
    import torch

    torch.set_num_threads(1)
    a, b = torch.randn(256, 256), torch.randn(256, 256)
    out = torch.empty(256, 256)
    for _ in range(50):
        torch.mm(a, b, out=out)
    n, cpu0 = 0, time.process_time()
    while time.process_time() - cpu0 < seconds:
        for _ in range(100):
            torch.mm(a, b, out=out)
        n += 100
    cpu = time.process_time() - cpu0
    return {"impl": "matmul", "gflops": 2 * 256**3 * n / cpu / 1e9, "matmuls": n, "cpu_s": cpu}


def worker_sb3(env_id: str, updates: int, learning_starts: int, seed: int) -> dict:
    import gymnasium as gym
    import stable_baselines3
    import torch
    from stable_baselines3 import SAC
    from stable_baselines3.common.callbacks import BaseCallback

    torch.set_num_threads(1)

    class Clock(BaseCallback):
        def __init__(self) -> None:
            super().__init__()
            self.start: tuple[float, float] | None = None

        def _on_step(self) -> bool:
            # SB3 trains after the env step of num_timesteps > learning_starts: start just before the first update
            if self.num_timesteps == learning_starts + 1 and self.start is None:
                self.start = (time.process_time(), time.perf_counter())
            return True

    env = gym.make(env_id)
    model = SAC(
        "MlpPolicy",
        env,
        learning_rate=3e-4,
        buffer_size=learning_starts + updates + 10,
        learning_starts=learning_starts,
        batch_size=BATCH,
        tau=0.005,
        gamma=0.99,
        train_freq=1,
        gradient_steps=1,
        ent_coef="auto",
        policy_kwargs={"net_arch": list(HIDDEN)},
        seed=seed,
        device="cpu",
        verbose=0,
    )
    clock = Clock()
    model.learn(total_timesteps=learning_starts + 1 + updates, callback=clock, progress_bar=False)
    cpu, wall = time.process_time() - clock.start[0], time.perf_counter() - clock.start[1]
    done = model._n_updates
    return {
        "impl": "sb3",
        "updates": done,
        "cpu_s": cpu,
        "wall_s": wall,
        "versions": {"stable_baselines3": stable_baselines3.__version__, "torch": torch.__version__},
        "networks": "actor and critics ReLU 256x256 (SB3 SAC defaults)",
    }


def worker_torchrl(
    env_id: str, updates: int, learning_starts: int, seed: int, fast: bool, critic_activation: str = "tanh"
) -> dict:
    """The expert recipe's SAC loop (recipes/expert/train.py, algo=sac), stepped by SACLoss or by WrittenOutSAC."""
    import warnings

    import torch
    import torchrl
    from torchrl.data import LazyTensorStorage, ReplayBuffer
    from torchrl.objectives import SACLoss, SoftUpdate

    from torchrl_irl.envs import make_env
    from torchrl_irl.networks import make_actor, make_qvalue
    from torchrl_irl.trainers import seed_everything
    from torchrl_irl.trainers.expert import SACStep, make_rollout_collector

    warnings.filterwarnings("ignore")
    torch.set_num_threads(1)
    seed_everything(seed)
    env = make_env(env_id, seed=seed)
    obs_dim = env.observation_spec["observation"].shape[-1]
    actor = make_actor(env.action_spec, obs_dim, hidden_sizes=HIDDEN)
    qvalue = make_qvalue(env.action_spec, obs_dim, hidden_sizes=HIDDEN, activation=critic_activation)
    with torch.no_grad():
        td = env.reset()
        actor(td)
        qvalue(td)
    loss = SACLoss(actor, qvalue, num_qvalue_nets=2, loss_function="l2", action_spec=env.action_spec)
    loss.make_value_estimator(gamma=0.99)
    target = SoftUpdate(loss, tau=0.005)
    optim = torch.optim.Adam(loss.parameters(), lr=3e-4)
    buffer = ReplayBuffer(storage=LazyTensorStorage(learning_starts + updates + 10), batch_size=BATCH)
    sac_step = SACStep(loss, optim, target, fast_path=fast)  # the recipe's step: WrittenOutSAC or SACLoss
    # the recipe's rhythm (frames_per_batch frames, then as many updates): the timed window is one batch of updates
    # and the next batch of frames collected with the updated policy, i.e. `updates` updates and env steps
    frames_per_batch = updates
    warmup = -(-learning_starts // frames_per_batch) * frames_per_batch
    collector = make_rollout_collector(  # the recipe's collector, as recipes/expert/train.py builds it for SAC
        env,
        actor,
        frames_per_batch=frames_per_batch,
        total_frames=warmup + frames_per_batch,
        init_random_frames=learning_starts,
        actions_only=True,
    )
    batches = iter(collector)
    frames = 0
    while frames < learning_starts:
        batch = next(batches)
        frames += batch.numel()
        buffer.extend(batch.reshape(-1))
    start = (time.process_time(), time.perf_counter())
    done = 0
    for _ in range(updates):
        sac_step.sample_step(buffer)  # SACTrainer.update's line
        done += 1
    batch = next(batches)  # the env steps of these updates, with the policy
    assert batch.numel() == updates
    cpu, wall = time.process_time() - start[0], time.perf_counter() - start[1]
    collector.shutdown()
    if fast and sac_step._fast is None:
        raise RuntimeError("the written-out SAC step is off (see the log); nothing to measure")
    return {
        "impl": ("fast" if fast else "sacloss") + ("-relu" if critic_activation == "relu" else ""),
        "updates": done,
        "frames_per_batch": frames_per_batch,
        "cpu_s": cpu,
        "wall_s": wall,
        "versions": {"torchrl": torchrl.__version__, "torch": torch.__version__},
        "networks": f"actor ReLU 256x256, critics {critic_activation} 256x256 (make_actor / make_qvalue)",
    }


def worker_step_only(impl: str, env_id: str, updates: int, learning_starts: int, seed: int) -> dict:
    """Updates alone (``--mode step``): ``learning_starts`` random env steps fill the replay, then ``updates``
    updates back to back, timed (no env steps or policy calls in the window). SB3: ``model.train(gradient_steps=N)``,
    its own update loop; ours: the recipe's update line on ``buffer.sample()``."""
    import warnings

    import torch

    warnings.filterwarnings("ignore")
    torch.set_num_threads(1)
    if impl == "sb3":
        import gymnasium as gym
        import stable_baselines3
        from stable_baselines3 import SAC

        model = SAC(
            "MlpPolicy",
            gym.make(env_id),
            learning_rate=3e-4,
            buffer_size=learning_starts + 10,
            learning_starts=learning_starts,
            batch_size=BATCH,
            tau=0.005,
            gamma=0.99,
            train_freq=1,
            gradient_steps=1,
            ent_coef="auto",
            policy_kwargs={"net_arch": list(HIDDEN)},
            seed=seed,
            device="cpu",
            verbose=0,
        )
        model.learn(total_timesteps=learning_starts, progress_bar=False)  # random steps only: no update yet
        assert model._n_updates == 0
        model.train(gradient_steps=5, batch_size=BATCH)  # warm-up
        cpu0, wall0 = time.process_time(), time.perf_counter()
        model.train(gradient_steps=updates, batch_size=BATCH)
        cpu, wall = time.process_time() - cpu0, time.perf_counter() - wall0
        versions = {"stable_baselines3": stable_baselines3.__version__, "torch": torch.__version__}
        return {"impl": "sb3", "updates": updates, "cpu_s": cpu, "wall_s": wall, "versions": versions}
    import torchrl
    from torchrl.data import LazyTensorStorage, ReplayBuffer
    from torchrl.envs.utils import RandomPolicy
    from torchrl.objectives import SACLoss, SoftUpdate

    from torchrl_irl.envs import make_env
    from torchrl_irl.networks import make_actor, make_qvalue
    from torchrl_irl.trainers import seed_everything
    from torchrl_irl.trainers.expert import SACStep

    seed_everything(seed)
    env = make_env(env_id, seed=seed)
    obs_dim = env.observation_spec["observation"].shape[-1]
    actor = make_actor(env.action_spec, obs_dim, hidden_sizes=HIDDEN)
    critic_activation = "relu" if impl.endswith("-relu") else "tanh"
    qvalue = make_qvalue(env.action_spec, obs_dim, hidden_sizes=HIDDEN, activation=critic_activation)
    buffer = ReplayBuffer(storage=LazyTensorStorage(learning_starts), batch_size=BATCH)
    rollout = env.rollout(learning_starts, RandomPolicy(env.action_spec), break_when_any_done=False)
    buffer.extend(rollout.reshape(-1))
    with torch.no_grad():
        actor(rollout[:1].clone())
        qvalue(rollout[:1].clone())
    loss = SACLoss(actor, qvalue, num_qvalue_nets=2, loss_function="l2", action_spec=env.action_spec)
    loss.make_value_estimator(gamma=0.99)
    target = SoftUpdate(loss, tau=0.005)
    optim = torch.optim.Adam(loss.parameters(), lr=3e-4)
    sac_step = SACStep(loss, optim, target, fast_path=impl.startswith("fast"))

    def update() -> None:
        sac_step.sample_step(buffer)  # SACTrainer.update's line

    for _ in range(5):  # warm-up
        update()
    cpu0, wall0 = time.process_time(), time.perf_counter()
    for _ in range(updates):
        update()
    cpu, wall = time.process_time() - cpu0, time.perf_counter() - wall0
    versions = {"torchrl": torchrl.__version__, "torch": torch.__version__}
    return {"impl": impl, "updates": updates, "cpu_s": cpu, "wall_s": wall, "versions": versions}


# ---------------------------------------------------------------------------------------------------------------
# the driver
# ---------------------------------------------------------------------------------------------------------------


def ensure_sb3_venv(venv: Path) -> Path:
    """The SB3 peer venv: created if missing, sharing this interpreter's site-packages (the same torch build)."""
    python = venv / "bin" / "python"
    probe = [str(python), "-c", "import stable_baselines3; print(stable_baselines3.__version__)"]
    if python.exists() and subprocess.run(probe, capture_output=True, check=False).returncode == 0:
        return python
    logger.warning("building the SB3 venv at %s (stable-baselines3 %s)", venv, SB3_VERSION)
    subprocess.run([sys.executable, "-m", "venv", str(venv)], check=True)
    site = subprocess.check_output(
        [str(python), "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])"], text=True
    ).strip()
    Path(site, "_torchrl_irl_base.pth").write_text(sysconfig.get_paths()["purelib"] + "\n")
    pkgs = [f"stable-baselines3=={SB3_VERSION}", "pandas", "python-dateutil", "six", "tzdata", "pytz"]
    subprocess.run([str(python), "-m", "pip", "install", "-q", "--no-deps", *pkgs], check=True)
    subprocess.run(probe, check=True, capture_output=True)
    return python


def run_worker(python: str, args: list[str]) -> dict:
    env = {**os.environ, "OMP_NUM_THREADS": "1", "MKL_NUM_THREADS": "1"}
    env["PYTHONPATH"] = os.pathsep.join([str(HERE.parent), env.get("PYTHONPATH", "")]).rstrip(os.pathsep)
    cmd = [python, str(Path(__file__).resolve()), "--worker", *args]
    proc = subprocess.run(cmd, capture_output=True, text=True, check=False, env=env)
    if proc.returncode != 0:
        raise RuntimeError(f"worker failed ({' '.join(cmd)}):\n{proc.stderr[-3000:]}")
    return json.loads(proc.stdout.strip().splitlines()[-1])


def summarise(runs: list[dict], matmuls: list[dict], flops: int) -> dict:
    rate = {impl: [r["updates_per_cpu_s"] for r in runs if r["impl"] == impl] for impl in IMPLS}
    by_rep: dict[int, dict[str, float]] = {}
    for r in runs:
        by_rep.setdefault(r["repeat"], {})[r["impl"]] = r["updates_per_cpu_s"]
    ratios = {k: [v[k.split("/")[0]] / v[k.split("/")[1]] for v in by_rep.values()] for k in RATIOS}
    gflops = [m["gflops"] for m in matmuls]

    def fractions(impl: str) -> list[float]:
        return [by_rep[m["repeat"]][impl] * flops / 1e9 / m["gflops"] for m in matmuls if impl in by_rep[m["repeat"]]]

    return {
        "median_updates_per_cpu_s": {k: statistics.median(v) for k, v in rate.items()},
        "best_updates_per_cpu_s": {k: max(v) for k, v in rate.items()},
        "per_repeat_ratios": ratios,
        "median_ratios": {k: statistics.median(v) for k, v in ratios.items()},
        "matmul_gflops": gflops,
        "flops_per_update": flops,
        "matmul_limit_updates_per_cpu_s": [g * 1e9 / flops for g in gflops],
        "fast_fraction_of_matmul_limit": fractions("fast"),
        "median_fast_fraction_of_matmul_limit": statistics.median(fractions("fast")),
        "fast_relu_fraction_of_matmul_limit": fractions("fast-relu"),
        "median_fast_relu_fraction_of_matmul_limit": statistics.median(fractions("fast-relu")),
    }


def render(raw: dict) -> str:
    s = raw["summary"]
    med, best = s["median_updates_per_cpu_s"], s["best_updates_per_cpu_s"]
    names = {
        "sb3": f"Stable-Baselines3 {raw['sb3_version']} SAC",
        "sacloss": "TorchRL SACLoss + Adam + SoftUpdate (recipes/expert, sac_fast_path=false)",
        "fast": "WrittenOutSAC (recipes/expert, sac_fast_path=true; tanh critics, the recipe's default)",
        "fast-relu": "WrittenOutSAC with ReLU critics (`make_qvalue(activation='relu')`: SB3's networks)",
    }
    lines = [
        "### SAC updates per CPU-second: Stable-Baselines3 vs TorchRL SACLoss vs the written-out step",
        "",
        f"{raw['env']} shapes (observation {OBS}, action {ACT}), 256×256 MLPs, batch {BATCH}, one update per env step "
        f"after {raw['learning_starts']} random steps, one thread; {raw['updates']} timed updates per run (with their "
        f"env steps and policy calls), {raw['repeats']} repeats, each run a fresh process, the four interleaved in "
        "rotating order. CPU seconds are the process's own; the machine is shared, so the per-repeat ratios (runs "
        "minutes apart) are what count.",
        "",
        "| implementation | updates per CPU-s (median) | best | per-repeat |",
        "|---|---|---|---|",
    ]
    for impl in IMPLS:
        per = ", ".join(f"{r['updates_per_cpu_s']:.1f}" for r in raw["runs"] if r["impl"] == impl)
        lines.append(f"| {names[impl]} | **{med[impl]:.1f}** | {best[impl]:.1f} | {per} |")
    ratios = s["median_ratios"]
    per = s["per_repeat_ratios"]
    lines += [
        "",
        "| ratio (median of per-repeat ratios) | value | per repeat |",
        "|---|---|---|",
        *(f"| {k} | **{ratios[k]:.2f}×** | {', '.join(f'{x:.2f}' for x in per[k])} |" for k in RATIOS),
        "",
        f"Matmul limit: a 256³ fp32 matmul ran at {', '.join(f'{g:.0f}' for g in s['matmul_gflops'])} GFLOP/s on one "
        f"thread (one measurement per repeat); one update is {s['flops_per_update'] / 1e9:.3f} GFLOP of matmuls "
        "(counted from the shapes), so the limit is "
        f"{', '.join(f'{x:.0f}' for x in s['matmul_limit_updates_per_cpu_s'])} updates per CPU-s and the written-out "
        f"step reaches **{s['median_fast_fraction_of_matmul_limit']:.0%}** of it with tanh critics, "
        f"**{s['median_fast_relu_fraction_of_matmul_limit']:.0%}** with ReLU critics (medians; per repeat "
        f"{', '.join(f'{x:.0%}' for x in s['fast_fraction_of_matmul_limit'])} and "
        f"{', '.join(f'{x:.0%}' for x in s['fast_relu_fraction_of_matmul_limit'])}).",
        "",
        "Networks: SB3's actor and critics are ReLU (its SAC defaults); the recipe's actor is ReLU and its critics "
        "tanh (`make_qvalue`, TorchRL's `MLP` default): the same shapes and matmuls, tanh costs more elementwise. "
        "`fast-relu` is the written-out step at SB3's networks (ReLU critics both sides). The TorchRL loop is the "
        "recipe's: `make_rollout_collector(..., actions_only=True)` (the policy sampled on plain tensors, writing "
        "only the action).",
        "",
        "Load (`uptime`) before each run: "
        + "; ".join(
            f"{r['impl']} #{r['repeat']}: {r['uptime_before'].split('load average:')[-1].strip()}" for r in raw["runs"]
        )
        + ".",
        f"{raw['stamp']}.",
        f"Command: `{raw['command']}`",
        "",
    ]
    if "step" in raw:
        lines += render_step(raw["step"], names)
    return "\n".join(lines)


def render_step(step: dict, names: dict[str, str]) -> list[str]:
    s = step["summary"]
    med, ratios, per = s["median_updates_per_cpu_s"], s["median_ratios"], s["per_repeat_ratios"]
    lines = [
        "#### The updates alone",
        "",
        f"The same four, {step['updates']} updates back to back after {step['learning_starts']} random env steps "
        "filled the replay (no env steps or policy calls in the timed window; SB3: `model.train(gradient_steps=N)`), "
        f"{step['repeats']} repeats, fresh processes, rotating order.",
        "",
        "| implementation | updates per CPU-s (median) | per-repeat |",
        "|---|---|---|",
    ]
    for impl in IMPLS:
        runs = ", ".join(f"{r['updates_per_cpu_s']:.1f}" for r in step["runs"] if r["impl"] == impl)
        lines.append(f"| {names[impl]} | **{med[impl]:.1f}** | {runs} |")
    lines += [
        "",
        "| ratio (median of per-repeat ratios) | value | per repeat |",
        "|---|---|---|",
        *(f"| {k} | **{ratios[k]:.2f}×** | {', '.join(f'{x:.2f}' for x in per[k])} |" for k in RATIOS),
        "",
        f"Matmul: {', '.join(f'{g:.0f}' for g in s['matmul_gflops'])} GFLOP/s; the written-out step reaches "
        f"**{s['median_fast_fraction_of_matmul_limit']:.0%}** of the matmul limit with tanh critics, "
        f"**{s['median_fast_relu_fraction_of_matmul_limit']:.0%}** with ReLU critics (per repeat "
        f"{', '.join(f'{x:.0%}' for x in s['fast_fraction_of_matmul_limit'])} and "
        f"{', '.join(f'{x:.0%}' for x in s['fast_relu_fraction_of_matmul_limit'])}).",
        "",
        "Load (`uptime`) before each run: "
        + "; ".join(
            f"{r['impl']} #{r['repeat']}: {r['uptime_before'].split('load average:')[-1].strip()}" for r in step["runs"]
        )
        + ".",
        f"{step['stamp']}.",
        f"Command: `{step['command']}`",
        "",
    ]
    return lines


def main() -> None:
    p = argparse.ArgumentParser()
    p.add_argument("--env", default="HalfCheetah-v5")
    p.add_argument("--updates", type=int, default=1000, help="timed updates per run")
    p.add_argument("--learning-starts", type=int, default=1000)
    p.add_argument("--repeats", type=int, default=3)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--sb3-venv", default=str(Path.home() / "venv-sb3"))
    p.add_argument("--render-only", action="store_true", help="re-render sac_speed.md from the raw JSON")
    p.add_argument(
        "--mode",
        choices=["loop", "step"],
        default="loop",
        help="loop: updates with their env steps (the recipe's loop); step: updates alone, added to the raw JSON",
    )
    p.add_argument("--worker", nargs="+", help=argparse.SUPPRESS)
    args = p.parse_args()
    if args.worker:
        kind, *rest = args.worker
        if kind == "matmul":
            res = worker_matmul()
        elif kind.endswith("-step"):
            res = worker_step_only(kind[: -len("-step")], rest[0], int(rest[1]), int(rest[2]), int(rest[3]))
        elif kind == "sb3":
            res = worker_sb3(rest[0], int(rest[1]), int(rest[2]), int(rest[3]))
        else:
            critic = "relu" if kind.endswith("-relu") else "tanh"
            res = worker_torchrl(
                rest[0],
                int(rest[1]),
                int(rest[2]),
                int(rest[3]),
                fast=kind.startswith("fast"),
                critic_activation=critic,
            )
        print(json.dumps(res))  # noqa: T201 - the worker's one line for the driver
        return
    from _common import RESULTS, commit, machine, stamp, write_result

    if args.render_only:
        write_result("sac_speed.md", render(json.loads((RESULTS / "sac_speed_raw.json").read_text())))
        return
    sb3_python = str(ensure_sb3_venv(Path(args.sb3_venv)))
    runs, matmuls = [], []
    common = [args.env, str(args.updates), str(args.learning_starts), str(args.seed)]
    suffix = "-step" if args.mode == "step" else ""
    for rep in range(args.repeats):
        order = list(IMPLS[rep % len(IMPLS) :] + IMPLS[: rep % len(IMPLS)])
        for impl in order:
            before = uptime()
            res = run_worker(sb3_python if impl == "sb3" else sys.executable, [impl + suffix, *common])
            res.update(
                repeat=rep,
                updates_per_cpu_s=res["updates"] / res["cpu_s"],
                updates_per_s=res["updates"] / res["wall_s"],
                uptime_before=before,
                uptime_after=uptime(),
            )
            logger.warning("repeat %d %s: %.1f updates per CPU-s", rep, impl, res["updates_per_cpu_s"])
            runs.append(res)
        mm = run_worker(sys.executable, ["matmul"])
        mm.update(repeat=rep, uptime_before=uptime())
        logger.warning("repeat %d matmul 256^3: %.1f GFLOP/s", rep, mm["gflops"])
        matmuls.append(mm)
    flops = flops_per_update()
    if args.mode == "step":  # beside the loop measurement already in the raw JSON
        raw = json.loads((RESULTS / "sac_speed_raw.json").read_text())
        raw["step"] = {
            "stamp": stamp(),
            "command": "python benchmarks/sac_speed.py " + " ".join(sys.argv[1:]),
            "updates": args.updates,
            "learning_starts": args.learning_starts,
            "repeats": args.repeats,
            "runs": runs,
            "matmul": matmuls,
            "summary": summarise(runs, matmuls, flops),
        }
        (RESULTS / "sac_speed_raw.json").write_text(json.dumps(raw, indent=2))
        text = render(raw)
        print(text)  # noqa: T201 - benchmarks report on stdout
        write_result("sac_speed.md", text)
        return
    raw = {
        "commit": commit(),
        "machine": machine(),
        "stamp": stamp(),
        "command": "python benchmarks/sac_speed.py " + " ".join(sys.argv[1:]),
        "env": args.env,
        "updates": args.updates,
        "learning_starts": args.learning_starts,
        "repeats": args.repeats,
        "sb3_version": next(r["versions"]["stable_baselines3"] for r in runs if r["impl"] == "sb3"),
        "runs": runs,
        "matmul": matmuls,
        "summary": summarise(runs, matmuls, flops),
    }
    RESULTS.mkdir(parents=True, exist_ok=True)
    (RESULTS / "sac_speed_raw.json").write_text(json.dumps(raw, indent=2))
    text = render(raw)
    print(text)  # noqa: T201 - benchmarks report on stdout
    write_result("sac_speed.md", text)


if __name__ == "__main__":
    logging.basicConfig(level=logging.WARNING)
    main()
