from __future__ import annotations

import json

import pytest
import torch
from torchrl.envs import ExplorationType, set_exploration_type
from torchrl.objectives import SoftUpdate

from tests.recipes.conftest import tb_event_files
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


def test_expert_recipe_trains_exports_and_resumes(recipe, tmp_path):
    mod = recipe("expert")
    export = tmp_path / "experts"
    args = ["env=Pendulum-v1", f"log_dir={tmp_path}", f"export_dir={export}", *TINY]
    first = mod.main([*args, "total_frames=300", "export=false"])
    assert first["frames"] == 300
    run_dir = tmp_path / "expert-sac_Pendulum-v1_seed0"
    assert tb_event_files(run_dir) and (run_dir / "checkpoints").exists()
    # resume continues from 300 frames up to 500, then exports
    summary = mod.main([*args, "total_frames=500", "resume=true"])
    assert summary["frames"] == 500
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
    from tests.recipes.test_bc_recipe import TINY as BC_TINY
    from torchrl_irl.data import assets_dir
    from torchrl_irl.integrity import write_manifest

    root = tmp_path / "my_assets"
    monkeypatch.setenv("TORCHRL_IRL_ASSETS", str(root))
    monkeypatch.chdir(tmp_path)  # not the repository: a ./assets/experts export would be invisible
    assert assets_dir() == root
    summary = recipe("expert").main(["env=Pendulum-v1", f"log_dir={tmp_path}", *TINY, "total_frames=300"])
    assert summary["export_root"] == str(root.resolve()) and (root / "Pendulum-v1" / "metadata.json").exists()
    assert not (tmp_path / "assets").exists()
    gail_args = [*ADV_TINY, "num_demos=2", "discriminator_hidden_sizes=[16]", "total_frames=256", f"log_dir={tmp_path}"]
    meta_file = root / "Pendulum-v1" / "metadata.json"
    meta = json.loads(meta_file.read_text())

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

    from torchrl_irl.trainers.backprop_sac import WrittenOutSAC
    from torchrl_irl.trainers.rundir import config_differences

    mod = recipe("expert")
    losses, fast_steps = [], []

    def soft_update(loss, tau):
        losses.append(loss)
        return SoftUpdate(loss, tau=tau)

    class Recorded(WrittenOutSAC):
        def step(self, batch, max_grad_norm=None):
            fast_steps.append(1)
            return super().step(batch, max_grad_norm)

    monkeypatch.setattr(mod, "SoftUpdate", soft_update)
    monkeypatch.setattr(mod, "WrittenOutSAC", Recorded)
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
