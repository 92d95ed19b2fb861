from __future__ import annotations

import json
import logging

import pytest
import torch
from torchrl.envs import ExplorationType, set_exploration_type
from torchrl.objectives import SoftUpdate

from tests.recipes.conftest import read_scalars, tb_event_files
from torchrl_irl.data import load_expert, load_expert_demos, load_metadata
from torchrl_irl.envs import make_env

TINY = [
    "init_random_frames=200",
    "frames_per_batch=100",
    "batch_size=32",
    "eval_interval=100000",
    "eval_episodes=2",
    "num_demo_episodes=2",
    "hidden_sizes=[16,16]",
    "checkpoint_interval=200",
]


def test_expert_recipe_trains_exports_and_resumes(recipe, tmp_path, caplog):
    mod = recipe("expert")
    export = tmp_path / "experts"
    args = ["env=Pendulum-v1", f"log_dir={tmp_path}", f"export_dir={export}", *TINY]
    first = mod.main([*args, "total_frames=300", "export=false"])
    assert first["frames"] == 300
    run_dir = tmp_path / "expert-sac_Pendulum-v1_seed0"
    assert tb_event_files(run_dir) and (run_dir / "checkpoints").exists()
    # resume continues from 300 frames up to 500, then exports
    with caplog.at_level(logging.WARNING, logger="torchrl_irl.data.experts"):
        summary = mod.main([*args, "total_frames=500", "resume=true"])
    assert summary["frames"] == 500
    # no evaluation during training (eval_interval > total_frames): the export cannot judge the curve, and says so
    unknown = [r.getMessage() for r in caplog.records if "flattened is unknown" in r.getMessage()]
    assert unknown and "at least 4 evaluations" in unknown[0], [r.getMessage() for r in caplog.records]
    meta = load_metadata("Pendulum-v1", export)
    for key in (
        "env_id",
        "versions",
        "seed",
        "frames",
        "command",
        "wall_time_s",
        "expert_return_mean",
        "expert_return_std",
        "random_return_mean",
    ):
        assert key in meta
    assert meta["frames"] == 500 and meta["versions"]["torchrl"].startswith("0.15")
    # the recorded command reproduces the run on any machine: no paths of this one, no resume flags
    assert meta["command"].startswith("python recipes/expert/train.py env=Pendulum-v1 ")
    assert str(tmp_path) not in meta["command"] and "resume=" not in meta["command"], meta["command"]
    demos = load_expert_demos("Pendulum-v1", root=export)
    assert demos.shape[0] == 400
    actor = load_expert("Pendulum-v1", root=export)
    with set_exploration_type(ExplorationType.DETERMINISTIC):
        td = make_env("Pendulum-v1").rollout(5, actor)
    assert td["action"].abs().max() <= 2.0
    assert json.loads((run_dir / "summary.json").read_text())["frames"] == 500


def test_ppo_expert_recipe_smoke(recipe, tmp_path):
    mod = recipe("expert")
    summary = mod.main(
        [
            "env=CartPole-v1",
            f"log_dir={tmp_path}",
            "total_frames=256",
            "ppo_frames_per_batch=128",
            "ppo_epochs=1",
            "export=false",
            "eval_episodes=1",
            "hidden_sizes=[16,16]",
        ]
    )
    assert summary["algo"] == "ppo" and summary["frames"] == 256
    assert torch.isfinite(torch.tensor(summary["eval_return"]))


def test_expert_exports_where_the_recipes_look(recipe, tmp_path, monkeypatch):
    """An expert trained from another working directory lands in the root the recipes read; GAIL and BC run on it.

    300 frames make no expert: one no better than random is refused up front, naming its metadata file under that
    root (not at the first evaluation, mid-run). The returns are set by hand (manifest rewritten) so that the test
    does not hang on which side of random a 300-frame policy lands.
    """
    from tests.recipes._adversarial import TINY as ADV_TINY
    from tests.recipes.bc.test_bc_recipe import TINY as BC_TINY
    from torchrl_irl.data import assets_dir
    from torchrl_irl.integrity import write_manifest

    root = tmp_path / "my_assets"
    monkeypatch.setenv("TORCHRL_IRL_ASSETS", str(root))
    monkeypatch.chdir(tmp_path)  # not the repository: a ./assets/experts export would be invisible
    assert assets_dir() == root
    summary = recipe("expert").main(["env=Pendulum-v1", f"log_dir={tmp_path}", *TINY, "total_frames=300"])
    assert summary["export_root"] == str(root.resolve()) and (root / "Pendulum-v1" / "metadata.json").exists()
    assert not (tmp_path / "assets").exists()
    gail_args = [*ADV_TINY, "discriminator_hidden_sizes=[16]", "total_frames=256", f"log_dir={tmp_path}"]  # 2 demos
    meta_file = root / "Pendulum-v1" / "metadata.json"
    meta = json.loads(meta_file.read_text())
    assert meta["demo_terminated_episodes"] == 0 and meta["demo_terminated_lengths"] == []  # Pendulum never ends

    def set_random_return(value: float) -> None:
        meta["random_return_mean"] = value
        meta_file.write_text(json.dumps(meta))
        write_manifest(root / "Pendulum-v1", ignore=("demos",))

    set_random_return(meta["expert_return_mean"])  # no better than random (what 300 frames usually give)
    with pytest.raises(ValueError, match=f"{meta_file}: expert_return_mean=.* must exceed random_return_mean"):
        recipe("gail").main(gail_args)
    set_random_return(meta["expert_return_mean"] - 100.0)
    gail = recipe("gail").main(gail_args)
    assert gail["demo_transitions"] == 400 and gail["expert_return_mean"] == summary["expert_return_mean"]
    bc = [a for a in BC_TINY if not a.startswith("num_demos=")]
    out = recipe("bc").main([*bc, "num_demos=2", "val_fraction=0.5", "num_steps=50", f"log_dir={tmp_path}"])
    assert out["expert_return_mean"] == summary["expert_return_mean"]


def test_expert_checkpoint_from_the_sacloss_step_resumes_on_the_fast_step(recipe, tmp_path, monkeypatch):
    """A checkpoint written with sac_fast_path=false (TorchRL's SACLoss step, today's layout: the loss's state
    dict with its target critics and log-alpha, Adam's state over loss.parameters()) resumes with the written-out
    step, which continues it as the SACLoss step would: the same parameters 200 updates later, to float32 rounding
    amplified over 200 steps of a live run. A config without the key (checkpoints made before it) resumes too."""
    import shutil

    import torchrl_irl.trainers.expert as expert_trainers
    from torchrl_irl.trainers.backprop_sac import WrittenOutSAC
    from torchrl_irl.trainers.rundir import config_differences

    mod = recipe("expert")
    losses, fast_steps = [], []

    def soft_update(loss, tau):
        losses.append(loss)
        return SoftUpdate(loss, tau=tau)

    class Recorded(WrittenOutSAC):
        def step_tensors(self, data, max_grad_norm=None):  # step() and SACStep.sample_step() both end here
            fast_steps.append(1)
            return super().step_tensors(data, max_grad_norm)

    monkeypatch.setattr(mod, "SoftUpdate", soft_update)
    monkeypatch.setattr(expert_trainers, "WrittenOutSAC", Recorded)
    args = ["env=Pendulum-v1", *TINY, "export=false"]
    mod.main([*args, f"log_dir={tmp_path / 'a'}", "total_frames=300", "sac_fast_path=false"])
    assert not fast_steps
    run = "expert-sac_Pendulum-v1_seed0"
    shutil.copytree(tmp_path / "a" / run, tmp_path / "b" / run, ignore=shutil.ignore_patterns(".lock"))
    mod.main([*args, f"log_dir={tmp_path / 'a'}", "total_frames=500", "resume=true", "sac_fast_path=true"])
    assert len(fast_steps) == 200  # the resumed run stepped the written-out path
    mod.main([*args, f"log_dir={tmp_path / 'b'}", "total_frames=500", "resume=true", "sac_fast_path=false"])
    assert len(fast_steps) == 200
    first, fast, ref = (loss.state_dict() for loss in losses[-3:])
    assert list(fast) == list(ref)
    moved = max((fast[k] - first[k]).abs().max().item() for k in fast if k.startswith(("target", "qvalue", "log")))
    worst = max((fast[k] - ref[k]).abs().max().item() for k in fast)
    assert moved > 1e-2 and worst < 1e-3, (moved, worst)
    refused, _ = config_differences({"env": "Pendulum-v1"}, {"env": "Pendulum-v1", "sac_fast_path": True})
    assert not refused


#: The last commit with the expert recipe's loop written inline (its checkpoints must resume with the trainers).
INLINE_RECIPE_COMMIT = "bbc48cd95004b84e0c61330e29c19f5ecf1ed010"


def _untyped_config(path, argv):
    """The flat ``config.yaml`` reader the recipes had at that commit (``load_config``): the YAML with the
    ``key=value`` overrides merged in. The library reads typed configs only now; what this test protects is the
    old recipe's *checkpoint*, so the old reader lives here, as far as the old recipe needs it."""
    from omegaconf import OmegaConf

    cfg = OmegaConf.load(path)
    cfg.merge_with_dotlist([a for a in (argv or []) if a != "--debug"])
    OmegaConf.set_struct(cfg, True)
    return cfg


def _recipe_at(commit: str, directory, monkeypatch):
    """``recipes/expert/{train.py,config.yaml}`` as they were at ``commit``, imported from ``directory``."""
    import importlib.util
    import shutil
    import subprocess
    import sys

    import torchrl_irl.trainers
    from tests.recipes.conftest import ROOT

    if shutil.which("git") is None or not (ROOT / ".git").exists():
        pytest.skip("needs a git checkout of the repository (reads the recipe of an earlier commit)")
    directory.mkdir(parents=True)
    for name in ("train.py", "config.yaml"):
        text = subprocess.run(
            ["git", "-C", str(ROOT), "show", f"{commit}:recipes/expert/{name}"], check=True, capture_output=True
        ).stdout
        (directory / name).write_bytes(text)
    monkeypatch.setattr(torchrl_irl.trainers, "load_config", _untyped_config, raising=False)
    spec = importlib.util.spec_from_file_location("recipe_expert_inline", directory / "train.py")
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module
    spec.loader.exec_module(module)
    return module


def test_checkpoint_of_the_inline_recipe_resumes_with_the_trainer(recipe, tmp_path, monkeypatch):
    """A run checkpointed by the recipe before SACTrainer existed resumes with it: every component restored."""
    old = _recipe_at(INLINE_RECIPE_COMMIT, tmp_path / "old_recipe", monkeypatch)
    args = ["env=Pendulum-v1", f"log_dir={tmp_path}", "export=false", *TINY]
    assert old.main([*args, "total_frames=300"])["frames"] == 300  # 200 SAC updates (from 200 frames on)

    mod = recipe("expert")
    seen = {}

    class Recording(mod.SACTrainer):
        def train(self):
            seen["progress"] = dict(self.progress)
            seen["replay"] = len(self.replay_buffer)
            seen["optim_state"] = len(self.sac_step.optimizer.state)
            return super().train()

    monkeypatch.setattr(mod, "SACTrainer", Recording)
    summary = mod.main([*args, "total_frames=500", "resume=true"])
    assert seen["progress"]["frames"] == 300 and seen["progress"]["updates"] == 200
    assert seen["progress"]["wall_time_s"] > 0
    assert seen["replay"] == 300 and seen["optim_state"] > 0  # the replay and Adam's moments came back
    assert summary["frames"] == 500 and summary["wall_time_s"] > seen["progress"]["wall_time_s"]
    scalars = read_scalars(tmp_path / "expert-sac_Pendulum-v1_seed0")
    assert sorted({s for s, _ in scalars["loss_actor"]}) == [200, 300, 400, 500]  # 2 batches old, 2 new


def test_sac_trainer_calls_any_step_object_utd_times_per_frame():
    """The SAC step is a part: any ``step(batch) -> metrics`` slots in (a written-out SAC step, a test double)."""
    from functools import partial

    from torchrl.data import LazyTensorStorage, ReplayBuffer

    from torchrl_irl.networks import make_actor
    from torchrl_irl.trainers import SACTrainer
    from torchrl_irl.trainers.base import TrainerHooks
    from torchrl_irl.trainers.expert import make_rollout_collector

    env = make_env("Pendulum-v1", seed=0)
    actor = make_actor(env.action_spec, env.observation_spec["observation"].shape[-1], hidden_sizes=(8,))
    with torch.no_grad():
        actor(env.reset())
    calls = []

    def step(batch):
        calls.append(batch.shape[0])
        return {"loss_actor": torch.tensor(float(len(calls)))}

    logged = []
    trainer = SACTrainer(
        partial(make_rollout_collector, env, actor, frames_per_batch=100),
        ReplayBuffer(storage=LazyTensorStorage(1000), batch_size=16),
        step,
        total_frames=400,
        init_random_frames=200,
        utd_ratio=0.5,
        hooks=TrainerHooks(log=lambda m, s: logged.append((s, m)), progress=False),
    )
    result = trainer.train()
    assert result.steps == 400 and trainer.progress["frames"] == 400 and trainer.progress["updates"] == 150
    assert calls == [16] * 150  # from 200 frames on: 3 batches of 100 frames, 50 steps each
    assert [s for s, _ in logged] == [100, 200, 300, 400]
    assert [m.get("loss_actor") for _, m in logged] == [None, 50.0, 100.0, 150.0]
