#!/usr/bin/env bash
# The wheel as a user gets it: build the sdist and the wheel, twine check them, install the wheel into a fresh
# venv (torch's CPU build first), then from an empty directory, with nothing of the checkout on the path:
# the console script and python -m answer --help, every shipped expert and demo set loads with its integrity
# checks, a tiny GAIL and BC run finish, and the expert recipe exports to the user's data dir (not site-packages),
# where the loaders then find it first.
#
#     .ci/wheel_smoke.sh            # from the repository root, in a venv with pip (.ci/run calls it)
#     WHEEL_SMOKE_VENV=/tmp/v .ci/wheel_smoke.sh   # reuse a venv that has the dependencies (the wheel is reinstalled)
#
# A few minutes on 2 cores, most of it installing the venv's dependencies. Exits non-zero at the first failure.
set -euo pipefail
cd "$(dirname "$0")/.."
ROOT=$PWD
T0=$SECONDS
TMP=$(mktemp -d)
# kept for inspection when a step fails
trap 'rc=$?; if [ $rc -eq 0 ]; then rm -rf "$TMP"; else echo "wheel smoke FAILED (exit $rc); files in $TMP"; fi' EXIT
step() { echo "wheel smoke [$((SECONDS - T0)) s]: $*"; }
# expect FILE PATTERN: the file holds the pattern, else its tail and exit 1
expect() { grep -q -- "$2" "$1" || { echo "expected '$2' in $1:"; tail -30 "$1"; exit 1; }; }

step "build sdist + wheel, twine check"
python -m pip install --quiet build twine
# from a copy of the working tree's files (tracked and untracked, not ignored): the build's staging folders
# never appear in the checkout, and a stray ignored file (runs/, a venv) never reaches the sdist
SRC=.
if git rev-parse --is-inside-work-tree >/dev/null 2>&1; then
    SRC=$TMP/src
    mkdir "$SRC"
    git ls-files -z --cached --others --exclude-standard | while IFS= read -r -d '' f; do
        [ -e "$f" ] && cp --parents -p -- "$f" "$SRC/"
    done
fi
python -m build --outdir "$TMP/dist" "$SRC" >"$TMP/build.log" 2>&1 || { tail -40 "$TMP/build.log"; exit 1; }
python -m twine check --strict "$TMP"/dist/*
WHEEL=$(ls "$TMP"/dist/torchrl_irl-*.whl)

VENV=${WHEEL_SMOKE_VENV:-$TMP/venv}
PY=$VENV/bin/python
if [ -z "${WHEEL_SMOKE_VENV:-}" ]; then
    step "fresh venv: torch==2.13.0 (CPU) first, then the wheel"
    python -m venv "$VENV"
    $PY -m pip install --quiet --upgrade pip
    $PY -m pip install --quiet torch==2.13.0
    $PY -m pip install --quiet "$WHEEL"
else
    step "venv $VENV: the wheel reinstalled (its dependencies as they are)"
    $PY -m pip install --quiet --force-reinstall --no-deps "$WHEEL"
fi

mkdir "$TMP/empty"
cd "$TMP/empty"
unset PYTHONPATH TORCHRL_IRL_ASSETS
export XDG_DATA_HOME=$TMP/xdg
SITE=$($PY -c "import sysconfig; print(sysconfig.get_paths()['purelib'])")
find "$SITE/torchrl_irl" -type f ! -name '*.pyc' | sort >"$TMP/site_before.txt"

step "torchrl-irl --help, torchrl-irl gail --help, python -m torchrl_irl.recipes.bc --help"
"$VENV/bin/torchrl-irl" --help >"$TMP/help.txt"
head -3 "$TMP/help.txt"
for algo in gail airl bc dagger expert; do expect "$TMP/help.txt" "^  $algo "; done
"$VENV/bin/torchrl-irl" gail --help >"$TMP/gail_help.txt"
expect "$TMP/gail_help.txt" "discriminator_batch_size"
$PY -m torchrl_irl.recipes.bc --help >"$TMP/bc_help.txt"
expect "$TMP/bc_help.txt" "num_steps"

step "every shipped expert and demo set loads (integrity checked), load_dataset('torchrl_irl:Pendulum-v1')"
$PY - "$SITE" "$ROOT" <<'PYEOF'
import logging
import sys
from pathlib import Path

site, root = Path(sys.argv[1]).resolve(), Path(sys.argv[2]).resolve()
logging.basicConfig(level=logging.WARNING)
import torchrl_irl
from torchrl.data.datasets import load_dataset
from torchrl_irl.data import available_experts, expert_dir, load_expert, load_expert_demos, shipped_assets_dir

assert Path(torchrl_irl.__file__).resolve().is_relative_to(site), torchrl_irl.__file__
assert not any(Path(p or ".").resolve().is_relative_to(root) for p in sys.path), "the checkout is on sys.path"
assert shipped_assets_dir().resolve() == site / "torchrl_irl" / "_experts", shipped_assets_dir()
shipped = available_experts()
want = sorted(p.name for p in (root / "assets" / "experts").iterdir() if (p / "metadata.json").exists())
assert sorted(e.replace("/", "_") for e in shipped) == want, (shipped, want)
for env_id in shipped:
    assert expert_dir(env_id).parent == shipped_assets_dir(), expert_dir(env_id)
    load_expert(env_id)
    n = load_expert_demos(env_id).shape[0]
    print(f"  {env_id}: expert and {n} demo transitions")
assert load_dataset("torchrl_irl:Pendulum-v1", batch_size=8).sample().batch_size == (8,)
print(f"  torchrl_irl {torchrl_irl.__version__}: {len(shipped)} experts")
PYEOF

step "tiny GAIL run (torchrl-irl gail) and tiny BC run (python -m torchrl_irl.recipes.bc) from the empty dir"
TINY="num_threads=1 progress=false eval_episodes=1 final_eval_episodes=1 hidden_sizes=[16,16]"
# shellcheck disable=SC2086
"$VENV/bin/torchrl-irl" gail env=Pendulum-v1 num_demos=2 num_envs=2 frames_per_batch=256 total_frames=256 \
    ppo_epochs=1 critic_epochs=1 cg_iters=3 eval_interval=256 checkpoint_interval=256 num_discriminator_updates=1 \
    discriminator_batch_size=64 log_dir=runs $TINY >"$TMP/gail.log" 2>&1 || { tail -30 "$TMP/gail.log"; exit 1; }
test -f runs/gail_Pendulum-v1_seed0/summary.json || { echo "no GAIL summary.json"; tail -30 "$TMP/gail.log"; exit 1; }
# shellcheck disable=SC2086
$PY -m torchrl_irl.recipes.bc env=Pendulum-v1 num_demos=3 num_steps=50 val_interval=25 eval_interval=50 \
    log_dir=runs num_threads=1 eval_episodes=1 final_eval_episodes=1 hidden_sizes=[16,16] >"$TMP/bc.log" 2>&1 \
    || { tail -30 "$TMP/bc.log"; exit 1; }
ls runs/bc*/summary.json >/dev/null

step "expert recipe exports to \$XDG_DATA_HOME/torchrl_irl/experts, never into site-packages; loaders read it first"
# shellcheck disable=SC2086
"$VENV/bin/torchrl-irl" expert env=Pendulum-v1 total_frames=200 init_random_frames=100 frames_per_batch=100 \
    batch_size=32 eval_interval=100000 num_demo_episodes=2 log_dir=runs num_threads=1 eval_episodes=1 \
    hidden_sizes=[16,16] >"$TMP/expert.log" 2>&1 || { tail -30 "$TMP/expert.log"; exit 1; }
test -f "$XDG_DATA_HOME/torchrl_irl/experts/Pendulum-v1/integrity.json" || { tail -30 "$TMP/expert.log"; exit 1; }
find "$SITE/torchrl_irl" -type f ! -name '*.pyc' | sort >"$TMP/site_after.txt"
diff "$TMP/site_before.txt" "$TMP/site_after.txt" || { echo "files written into site-packages (above)"; exit 1; }
$PY -c "
import logging; logging.basicConfig(level=logging.INFO, format='  %(message)s')
from torchrl_irl.data import load_expert_demos; load_expert_demos('Pendulum-v1')" >"$TMP/which.txt" 2>&1
expect "$TMP/which.txt" "the user's expert at $XDG_DATA_HOME/torchrl_irl/experts/Pendulum-v1, in place of the shipped one"
if "$VENV/bin/torchrl-irl" expert env=Pendulum-v1 total_frames=200 init_random_frames=100 frames_per_batch=100 \
    log_dir=runs run_name=refused "export_dir=$SITE/torchrl_irl/_experts" >"$TMP/refused.txt" 2>&1; then
    echo "an export_dir inside site-packages was accepted"; exit 1
fi
expect "$TMP/refused.txt" "inside the installed package"

step "the checkout's own script still runs: python recipes/gail/train.py --help"
cd "$ROOT"
python recipes/gail/train.py --help >"$TMP/checkout_help.txt"
expect "$TMP/checkout_help.txt" "discriminator_batch_size"

step "passed in $((SECONDS - T0)) s"
