"""Guided Policy Search with fitted linear-Gaussian dynamics: which piece falls short — the fit, the controller,
or the policy step?

    python benchmarks/gps_lg.py                       # Pendulum-v1 and InvertedPendulum-v5, seeds 0 1 2 (~5 min)

Three measurements per task and seed, on the same initial conditions as the GPS recipe's ``dynamics=lg`` rows
(``benchmarks/gps.py``):

1. **The fit.** ``lg_samples`` noisy rollouts of the initial controller per condition (exactly what
   :meth:`~torchrl_irl.trainers.gps.GuidedPolicySearch._fit_lg` samples), the ridge fit of
   :class:`~torchrl_irl.control.dynamics.LinearGaussianDynamics`, and its Jacobians ``[A_t B_t]`` against the
   model's own (autograd for Pendulum, finite differences of MuJoCo for InvertedPendulum) along the nominal
   trajectory: the median relative Frobenius error over conditions and steps, overall and on the steps where the
   nominal control sits on its bound (where the clipped exploration noise leaves ``B_t`` unidentified), for
   several ``lg_samples``.
2. **The controller.** The trajectory step alone (``coupling=false``, no policy) with the fitted derivatives
   versus with the model's, from the same initial guess: the real trajectory cost after each iteration, the
   line-search acceptance and the env samples used.
3. **The policy step** is the GPS table itself (``benchmarks/gps.py``: the policy alone vs BC of the same
   trajectories); not repeated here.

Raw numbers go to ``benchmarks/results/gps_lg_raw.json`` with the commit and machine, the table to
``gps_lg.md``.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys

import numpy as np
import torch
from _common import RESULTS, commit, machine, stamp, write_result
from tensordict.nn import TensorDictModule
from torch import nn

from torchrl_irl.control import trajectory_cost
from torchrl_irl.control.tasks import make_task
from torchrl_irl.objectives.gps import GPSPolicyLoss
from torchrl_irl.trainers.gps import GuidedPolicySearch

TASKS = {  # name -> (env, make_task kwargs, conditions, trajectory steps, iLQR iterations per step, lg_samples)
    "pendulum_lg": ("Pendulum-v1", {"initial_guess": "auto"}, 16, 3, 3, 10),
    "inverted_pendulum_lg": ("InvertedPendulum-v5", {"initial_guess": "zeros", "horizon": 100}, 4, 6, 5, 20),
}
EXPLORATIONS = ("controller", "tracking")  # the fit's sampling feedback: GuidedPolicySearch(lg_tracking=False/True)


def _gps(task, x0, dynamics: str, lg_samples: int, seed: int, exploration: str) -> GuidedPolicySearch:
    obs_dim = task.observation(x0[:1]).shape[-1]
    actor = TensorDictModule(nn.Linear(obs_dim, task.action_dim), ["observation"], ["action"])
    loss = GPSPolicyLoss(actor)
    return GuidedPolicySearch(
        task,
        loss,
        torch.optim.Adam(loss.parameters()),
        x0,
        dynamics=dynamics,
        lg_samples=lg_samples,
        lg_tracking=exploration == "tracking",
        coupling=False,
        generator=torch.Generator().manual_seed(seed),
    )


def fit_error(task, x0, lg_samples: int, seed: int, exploration: str) -> dict:
    """Fitted vs the model's Jacobians along the initial guess's nominal trajectory (iteration 0's fit)."""
    gps = _gps(task, x0, "lg", lg_samples, seed, exploration)
    fit = gps._fit_lg()
    T = task.horizon
    F_x, F_u = task.dynamics.linearize(gps.X[:, :T], gps.U)
    true = torch.cat([F_x, F_u], -1)
    err = (torch.cat([fit.A, fit.B], -1) - true).flatten(-2).norm(dim=-1) / true.flatten(-2).norm(dim=-1)
    err_B = (fit.B - F_u).flatten(-2).norm(dim=-1) / F_u.flatten(-2).norm(dim=-1).clamp_min(1e-12)
    saturated = ((gps.U - task.control_high).abs() < 1e-9) | ((gps.U - task.control_low).abs() < 1e-9)
    saturated = saturated.any(-1)
    spread = (gps._lg_states - gps.X[:, None, :T]).norm(dim=-1)  # (B, N, T): samples' distance from nominal
    out = {
        "exploration": exploration,
        "lg_samples": lg_samples,
        "sample_distance_median": float(spread.median()),
        "env_samples": gps.env_samples,
        "rel_error_median": float(err.median()),
        "rel_error_B_median": float(err_B.median()),
        "saturated_fraction": float(saturated.double().mean()),
    }
    if saturated.any():
        out["rel_error_B_median_saturated"] = float(err_B[saturated].median())
    if (~saturated).any():
        out["rel_error_B_median_free"] = float(err_B[~saturated].median())
    return out


def controller(
    task, x0, dynamics: str, steps: int, ilqr_iterations: int, lg_samples: int, seed: int, exploration: str
) -> dict:
    """The trajectory step alone (no policy, no coupling), ``steps`` times, with fitted or model derivatives."""
    gps = _gps(task, x0, dynamics, lg_samples, seed, exploration)
    gps.first_ilqr_iterations = gps.ilqr_iterations = ilqr_iterations
    costs = [float(trajectory_cost(task.cost, gps.X, gps.U).mean())]
    accepted = []
    for _ in range(steps):
        res = gps.trajectory_step()
        gps.iteration += 1
        costs.append(float(trajectory_cost(task.cost, gps.X, gps.U).mean()))
        accepted.append(float((res.step_sizes > 0).double().mean()) if res.step_sizes.numel() else 0.0)
    label = f"lg, lg_tracking={str(exploration == 'tracking').lower()}" if dynamics == "lg" else "model"
    return {"dynamics": label, "cost": costs, "accepted_fraction": accepted, "env_samples": gps.env_samples}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--tasks", nargs="+", default=list(TASKS), choices=list(TASKS))
    parser.add_argument("--seeds", nargs="+", type=int, default=[0, 1, 2])
    parser.add_argument("--samples", nargs="+", type=int, default=[5, 10, 20, 40])
    parser.add_argument("--render-only", action="store_true")
    parser.add_argument("--append", action="store_true", help="add these runs to the existing gps_lg_raw.json")
    args = parser.parse_args()
    path = "gps_lg_raw.json"
    if args.render_only:
        render(json.loads((RESULTS / path).read_text()))
        return
    torch.set_num_threads(1)
    raw = {
        "commit": commit(),
        "machine": machine(),
        "command": "python benchmarks/gps_lg.py " + " ".join(sys.argv[1:]),
        "load": subprocess.run(["uptime"], capture_output=True, text=True).stdout.strip(),
        "runs": {},
    }
    if args.append and (RESULTS / path).exists():
        previous = json.loads((RESULTS / path).read_text())
        raw["runs"] = previous["runs"]
        raw["command"] = previous["command"] + " && " + raw["command"]
        raw["commit"] = ", ".join(dict.fromkeys([*previous["commit"].split(", "), raw["commit"]]))
        raw["load"] = previous["load"] + "; " + raw["load"]
    for name in args.tasks:
        env, kwargs, conditions, steps, iters, lg_samples = TASKS[name]
        task = make_task(env, **kwargs)
        for seed in args.seeds:
            x0 = task.initial_states([seed * 1000 + i for i in range(conditions)])
            torch.manual_seed(seed)
            entry = {
                "fit": [fit_error(task, x0, n, seed, e) for e in EXPLORATIONS for n in args.samples],
                "controller": [
                    *(controller(task, x0, "lg", steps, iters, lg_samples, seed, e) for e in EXPLORATIONS),
                    controller(task, x0, "model", steps, iters, lg_samples, seed, "controller"),
                ],
            }
            raw["runs"][f"{name}/seed{seed}"] = entry
            write_result(path, json.dumps(raw, indent=2) + "\n")
            print(f"{name}/seed{seed}: {entry['fit'][1]} {[c['cost'][-1] for c in entry['controller']]}", flush=True)
    render(raw)


def _label(dynamics: str) -> str:
    """The derivatives' label; raw files of commit 897520b spell lg_tracking as exploration=controller/tracking."""
    return dynamics.replace("exploration=controller", "lg_tracking=false").replace(
        "exploration=tracking", "lg_tracking=true"
    )


def render(raw: dict) -> None:
    lines = [
        "### GPS with fitted linear-Gaussian dynamics: the fit and the controller, measured",
        "",
        f"{stamp() if raw['commit'] == commit() else 'commit `' + raw['commit'] + '`, machine: ' + raw['machine']}. "
        f"Command: `{raw['command']}`. Load: `{raw['load']}`. Mean ± std over seeds.",
        "",
        "| task | exploration | lg_samples | env samples per fit | samples' median distance from the nominal state | "
        "median rel. error of [A B] | of B, control on its bound | of B, control free |",
        "|---|---|---|---|---|---|---|---|",
    ]

    def ms(xs: list[float]) -> str:
        xs = [x for x in xs if x is not None]
        return f"{np.mean(xs):.3f} ± {np.std(xs):.3f}" if xs else "—"

    tasks: dict[str, str] = {}  # name -> "name (seeds …)"
    for key in raw["runs"]:
        name, seed = key.split("/seed")
        tasks[name] = f"{tasks[name][:-1]}, {seed})" if name in tasks else f"{name} (seeds {seed})"
    for name in tasks:
        entries = [e for k, e in raw["runs"].items() if k.split("/")[0] == name]
        for i, f0 in enumerate(entries[0]["fit"]):
            fits = [e["fit"][i] for e in entries]
            lines.append(
                f"| {tasks[name]} | {f0['exploration']} | {f0['lg_samples']} | {f0['env_samples']} | "
                f"{ms([f['sample_distance_median'] for f in fits])} | {ms([f['rel_error_median'] for f in fits])} | "
                f"{ms([f.get('rel_error_B_median_saturated') for f in fits])} | "
                f"{ms([f.get('rel_error_B_median_free') for f in fits])} |"
            )
    lines += [
        "",
        "| task | derivatives | real trajectory cost, per trajectory step (first: the initial guess) | "
        "line-search steps accepted | env samples |",
        "|---|---|---|---|---|",
    ]
    for name in tasks:
        entries = [e for k, e in raw["runs"].items() if k.split("/")[0] == name]
        for j, c0 in enumerate(entries[0]["controller"]):
            cs = [e["controller"][j] for e in entries]
            cost = np.array([c["cost"] for c in cs])
            acc = np.array([c["accepted_fraction"] for c in cs]).mean()
            lines.append(
                f"| {tasks[name]} | {_label(c0['dynamics'])} | "
                + " → ".join(f"{m:.2f}" for m in cost.mean(0))
                + f" | {acc:.2f} | {int(np.mean([c['env_samples'] for c in cs]))} |"
            )
    lines.append("")
    write_result("gps_lg.md", "\n".join(lines))


if __name__ == "__main__":
    main()
