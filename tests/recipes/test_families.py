"""Every recipe on every env family: what a recipe cannot do on an env is refused in the fast pre-check, with the
alternative named, before torch loads or the env is built for training; what it can do passes the pre-check.

The families: a discrete gymnasium env (CartPole-v1), a terminating MuJoCo env (InvertedPendulum-v5; Hopper-v5
where a recipe is written for named envs), a dm-control env (dm_control/cheetah-run) and a continuous
never-terminating gymnasium env (Pendulum-v1). ``benchmarks/env_families.py`` runs each accepted pair's tiny
command for real (the table in docs/howto/own-env.md); the test below keeps that table's refusals equal to the
pre-check's.
"""

from __future__ import annotations

import json
import re
import subprocess
import sys
from pathlib import Path

import pytest

from torchrl_irl.config import ConfigError, load, schema_of
from torchrl_irl.config.env_defaults import ENVS_ONLY, GPS_ENVS, ILQR_ENVS, POINT_MASS, TABULAR_WORLDS
from torchrl_irl.config.render import recipe_config_class

ROOT = Path(__file__).resolve().parents[2]
FAMILIES = ("CartPole-v1", "InvertedPendulum-v5", "dm_control/cheetah-run", "Pendulum-v1")
RECIPES = sorted(p.parent.name for p in (ROOT / "recipes").glob("*/train.py"))

_TERMINATING = r"allow_variable_horizon=true"
#: (recipe, env) -> what the refusal must name (a regex): the alternative.
REFUSED: dict[tuple[str, str], str] = {
    **{("gps", e): r"gps optimises trajectories.*Fix: use recipes/expert" for e in ("CartPole-v1", FAMILIES[2])},
    ("gps", "Hopper-v5"): r"Fix: use recipes/expert",
    **{("gcl_ilqr", e): r"gcl_ilqr plans with iLQR.*Fix: use recipes/gcl " for e in ("CartPole-v1", FAMILIES[2])},
    ("gcl_ilqr", "Hopper-v5"): r"Fix: use recipes/gcl ",
    **{("maxent", e): r"maxent is tabular.*Fix: use recipes/gail" for e in FAMILIES},
    **{("conditional", e): r"command-conditioned.*Fix: use recipes/bc or recipes/dagger" for e in FAMILIES},
    **{(r, e): rf"{r} has no absorbing state.*{_TERMINATING}" for r in ("density", "preference") for e in FAMILIES[:2]},
}

# Run each refused command as a user would (the recipe file as __main__), all in one interpreter where torch cannot
# be imported (a command the pre-check lets through stops at the recipe's first heavy import instead of training):
# exit status, the CPU seconds the pre-check took (the machine's load left out) and its one line.
_DRIVER = """
import contextlib, io, json, runpy, sys, time
sys.modules["torch"] = None  # `import torch` raises: nothing past the pre-check runs
out = {}
for recipe, env in json.loads(sys.argv[1]):
    sys.argv = ["train.py", f"env={env}"]
    err, t0, code = io.StringIO(), time.process_time(), None
    with contextlib.redirect_stderr(err):
        try:
            runpy.run_path(f"recipes/{recipe}/train.py", run_name="__main__")
        except SystemExit as e:
            code = e.code
        except ImportError as e:
            code = f"passed the pre-check ({e})"
    out[f"{recipe}|{env}"] = [code, time.process_time() - t0, err.getvalue()]
print(json.dumps(out))
"""


@pytest.fixture(scope="module")
def precheck() -> dict[str, list]:
    pairs = json.dumps(sorted(REFUSED))
    proc = subprocess.run(
        [sys.executable, "-c", _DRIVER, pairs], cwd=ROOT, capture_output=True, text=True, timeout=600, check=False
    )
    assert proc.returncode == 0, proc.stderr[-3000:]
    return json.loads(proc.stdout.strip().splitlines()[-1])


@pytest.mark.parametrize("recipe,env", sorted(REFUSED), ids=[f"{r}-{e}" for r, e in sorted(REFUSED)])
def test_precheck_refuses_with_the_alternative(precheck, recipe, env):
    code, seconds, stderr = precheck[f"{recipe}|{env}"]
    assert code == 2, f"{recipe} on {env}: {code}; {stderr}"
    line = stderr.splitlines()[0]
    assert line.startswith(f"error: env={env}: {recipe} "), line
    assert re.search(REFUSED[recipe, env], line), line
    assert seconds < 3, f"{recipe} on {env}: the pre-check took {seconds:.1f} CPU seconds"


@pytest.mark.parametrize("recipe", RECIPES)
def test_every_other_family_passes_the_precheck(recipe):
    cls = recipe_config_class(ROOT / "recipes" / recipe / "train.py")
    for env in FAMILIES:
        if (recipe, env) in REFUSED:
            with pytest.raises(ConfigError):
                load(cls, [f"env={env}"])  # the same refusal through load (a recipe's main)
        else:
            load(cls, [f"env={env}"])


def test_env_tables_match_the_library():
    from torchrl_irl.conditional.env import POINT_MASS_ENV_ID
    from torchrl_irl.control.tasks import TASKS
    from torchrl_irl.trainers.gcl_ilqr import ILQR_ENVS as TRAINER_ILQR_ENVS

    assert GPS_ENVS == TASKS
    assert ILQR_ENVS == tuple(TRAINER_ILQR_ENVS)
    assert POINT_MASS == POINT_MASS_ENV_ID
    maxent = schema_of(recipe_config_class(ROOT / "recipes" / "maxent" / "train.py"))
    assert TABULAR_WORLDS == maxent.paths["env.id"].choices
    assert set(ENVS_ONLY) == {"gps", "gcl_ilqr", "maxent", "conditional"}


def test_the_docs_table_is_the_precheck_of_today():
    """benchmarks/results/env_families_raw.json (docs/howto/own-env.md's table): its refusals are REFUSED's, and
    every other measured cell ran (or ran without an error until the benchmark's time limit); a cell not measured
    shows as such in the table."""
    raw = json.loads((ROOT / "benchmarks" / "results" / "env_families_raw.json").read_text())["cells"]
    assert {c["recipe"] for c in raw.values()} <= set(RECIPES) and {c["env"] for c in raw.values()} <= set(FAMILIES)
    measured = {(c["recipe"], c["env"]) for c in raw.values()}
    refused = {(c["recipe"], c["env"]) for c in raw.values() if c["outcome"] == "refused in the pre-check"}
    assert refused == set(REFUSED) & measured, "rerun: python benchmarks/env_families.py --recipes <the changed ones>"
    other = {k: c["outcome"] for k, c in raw.items() if (c["recipe"], c["env"]) not in REFUSED}
    failed = {k: o for k, o in other.items() if o != "runs" and not o.startswith("no error in")}
    assert not failed, f"cells that neither run nor are refused in the pre-check: {failed}"


def test_dagger_vectorised_collection_off_its_task_is_refused_in_the_precheck():
    cls = recipe_config_class(ROOT / "recipes" / "dagger" / "train.py")
    with pytest.raises(ConfigError, match=r"env=CartPole-v1: dagger steps several envs .*num_envs=4.*Fix: num_envs=1"):
        load(cls, ["env=CartPole-v1", "num_envs=4"])
    assert load(cls, ["env=PointMassNav-v0", "num_envs=4"]).collector.num_envs == 4
