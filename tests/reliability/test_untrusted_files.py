"""Issue 13, files: planted pickles never run, corrupted demos / experts / checkpoints are refused or skipped."""

from __future__ import annotations

import json
import logging
import os
import shutil
from pathlib import Path

import pytest
import torch

from tests.reliability._payload import plant_pickle
from torchrl_irl.data import load_demos, load_expert, load_metadata, shipped_assets_dir
from torchrl_irl.data.demos import save_demos
from torchrl_irl.integrity import IntegrityError, write_manifest

PENDULUM = "Pendulum-v1"


@pytest.fixture()
def expert_root(tmp_path: Path) -> Path:
    root = tmp_path / "experts"
    shutil.copytree(shipped_assets_dir() / PENDULUM, root / PENDULUM)
    return root


def _demo_dir(root: Path) -> Path:
    return root / PENDULUM / "demos"


# -- demos ---------------------------------------------------------------------------------------------------------
@pytest.mark.parametrize("remanifest", [False, True], ids=["as-planted", "manifest-rewritten-too"])
def test_planted_pickle_in_demos_is_refused_and_never_runs(expert_root, tmp_path, remanifest):
    marker = tmp_path / "MARKER"
    plant_pickle(_demo_dir(expert_root) / "data", marker)
    if remanifest:  # an attacker who also rewrites the hashes: pickle is still refused
        write_manifest(_demo_dir(expert_root))
    with pytest.raises(IntegrityError, match="pickle|not in integrity.json") as err:
        load_demos(_demo_dir(expert_root))
    assert str(_demo_dir(expert_root)) in str(err.value)
    assert not marker.exists()


def test_recipe_demo_root_with_planted_pickle_is_refused(expert_root, tmp_path, recipe_module):
    marker = tmp_path / "MARKER"
    plant_pickle(_demo_dir(expert_root) / "data", marker)
    with pytest.raises(IntegrityError):
        recipe_module("gail").main([f"demo_root={expert_root}", f"log_dir={tmp_path / 'runs'}", "progress=false"])
    assert not marker.exists()
    assert not (tmp_path / "runs" / "gail_Pendulum-v1_seed0" / "checkpoints").exists()


def test_truncated_demo_memmap_is_refused_and_left_untouched(expert_root):
    f = _demo_dir(expert_root) / "data" / "observation.memmap"
    half = f.stat().st_size // 2
    os.truncate(f, half)
    with pytest.raises(IntegrityError, match=r"observation\.memmap.*truncated") as err:
        load_demos(_demo_dir(expert_root))
    assert "git checkout assets/" in str(err.value)  # the fix
    assert f.stat().st_size == half  # never zero-filled / extended


def test_truncated_demo_memmap_is_refused_even_with_a_rewritten_manifest(expert_root):
    f = _demo_dir(expert_root) / "data" / "observation.memmap"
    os.truncate(f, f.stat().st_size // 2)
    write_manifest(_demo_dir(expert_root))
    with pytest.raises(IntegrityError, match="smaller than the required"):
        load_demos(_demo_dir(expert_root))


def test_meta_json_shape_edited_larger_is_refused(expert_root):
    meta_path = _demo_dir(expert_root) / "data" / "meta.json"
    size = (_demo_dir(expert_root) / "data" / "observation.memmap").stat().st_size
    meta = json.loads(meta_path.read_text())
    meta["observation"]["shape"][0] *= 2
    meta_path.write_text(json.dumps(meta))
    with pytest.raises(IntegrityError, match=r"meta\.json"):
        load_demos(_demo_dir(expert_root))
    write_manifest(_demo_dir(expert_root))  # also with matching hashes: the file is too small for the shape
    with pytest.raises(IntegrityError):
        load_demos(_demo_dir(expert_root))
    assert (_demo_dir(expert_root) / "data" / "observation.memmap").stat().st_size == size


def test_flipped_bytes_in_demos_are_detected(expert_root):
    f = _demo_dir(expert_root) / "data" / "action.memmap"
    raw = bytearray(f.read_bytes())
    raw[100] ^= 0xFF
    f.write_bytes(bytes(raw))
    with pytest.raises(IntegrityError, match=r"action\.memmap: SHA-256 differs"):
        load_demos(_demo_dir(expert_root))


@pytest.mark.parametrize("garbage", [b"\xff\xfe\x00garbage", b'{"observation": '])
def test_garbage_meta_json_names_the_file(expert_root, garbage):
    meta_path = _demo_dir(expert_root) / "data" / "next" / "meta.json"
    meta_path.write_bytes(garbage)
    write_manifest(_demo_dir(expert_root))  # past the hash check: the JSON error itself names the file
    with pytest.raises(IntegrityError, match=r"next/meta\.json is not valid JSON"):
        load_demos(_demo_dir(expert_root))


def test_garbage_metadata_json_names_the_file(expert_root):
    (expert_root / PENDULUM / "metadata.json").write_bytes(b"\x89PNG\r\n")
    with pytest.raises(IntegrityError, match=r"metadata\.json is not valid JSON"):
        load_metadata(PENDULUM, expert_root)


def test_demo_set_without_manifest_says_how_to_fix(expert_root):
    (_demo_dir(expert_root) / "integrity.json").unlink()
    with pytest.raises(IntegrityError, match="no integrity.json.*write_manifest"):
        load_demos(_demo_dir(expert_root))


def test_save_demos_writes_a_manifest_that_load_checks(tmp_path, demos):
    path = save_demos(demos, tmp_path / "mine")
    assert (path / "integrity.json").is_file()
    assert load_demos(path).shape == demos.shape


def test_shipped_assets_pass_their_manifests():
    from scripts.write_asset_manifests import main

    assert main(["--check"]) == 0


def test_expert_weights_altered_are_refused(expert_root):
    f = expert_root / PENDULUM / "policy.pt"
    f.write_bytes(f.read_bytes()[:-10])
    with pytest.raises(IntegrityError, match=r"policy\.pt"):
        load_expert(PENDULUM, root=expert_root)
    f.unlink()
    torch.save({"x": torch.zeros(1)}, f)  # a well-formed file that was not the exported one
    with pytest.raises(IntegrityError, match=r"policy\.pt: expected|SHA-256"):
        load_expert(PENDULUM, root=expert_root)


# -- checkpoints ---------------------------------------------------------------------------------------------------
def _component(checkpoint: Path, name: str) -> Path:
    from torchrl.checkpoint import Checkpoint

    return checkpoint / Checkpoint.manifest(checkpoint)["components"][name]["path"]


def _checkpoints(run_dir: Path) -> list[Path]:
    return sorted((run_dir / "checkpoints").glob("checkpoint-*"))


def _corrupt_pickle(ckpt: Path, tmp_path: Path) -> Path:
    marker = tmp_path / "MARKER"
    plant_pickle(_component(ckpt, "actor") / "state", marker)
    return marker


def _corrupt_truncate(ckpt: Path, tmp_path: Path) -> None:
    f = sorted((_component(ckpt, "actor") / "state").rglob("*.memmap"))[0]
    os.truncate(f, f.stat().st_size // 2)


def _corrupt_flip(ckpt: Path, tmp_path: Path) -> None:
    f = sorted((_component(ckpt, "actor") / "state").rglob("*.memmap"))[-1]
    raw = bytearray(f.read_bytes())
    raw[0] ^= 0x01
    f.write_bytes(bytes(raw))


def _corrupt_random(ckpt: Path, tmp_path: Path) -> None:
    f = sorted((_component(ckpt, "actor") / "state").rglob("*.memmap"))[0]
    f.write_bytes(os.urandom(f.stat().st_size))


@pytest.mark.parametrize("corrupt", [_corrupt_pickle, _corrupt_truncate, _corrupt_flip, _corrupt_random])
def test_corrupted_newest_checkpoint_falls_back_to_the_previous(gail_run, tmp_path, recipe_module, corrupt, caplog):
    """Two checkpoints (256, 512 frames); the newest is damaged: resume continues from 256, logs it, never
    runs a planted payload, and moves the damaged checkpoint aside (nothing deleted)."""
    log_dir, args = gail_run(tmp_path)
    run_dir = log_dir / "gail_Pendulum-v1_seed0"
    first, newest = _checkpoints(run_dir)
    marker = corrupt(newest, tmp_path)
    with caplog.at_level(logging.WARNING):
        summary = recipe_module("gail").main([*args, "total_frames=768", "resume=true"])
    assert summary["env_steps"] == 768 and summary["env_steps_this_session"] == 512  # resumed from 256
    assert "corrupted, falling back" in caplog.text
    assert list(run_dir.joinpath("checkpoints").glob(f"corrupt-{newest.name}-*"))
    if marker is not None:
        assert not marker.exists()


def test_stage_and_delete_leftovers_of_a_kill_in_the_first_write_never_block_resume(gail_run, tmp_path, recipe_module):
    log_dir, args = gail_run(tmp_path, frames=256)
    ckpt_dir = log_dir / "gail_Pendulum-v1_seed0" / "checkpoints"
    only = _checkpoints(ckpt_dir.parent)[0]
    # killed during the very first write: only a half-written stage directory, no checkpoint
    os.replace(only, ckpt_dir / f".{only.name}.stage-0123abcd")
    (ckpt_dir / ".checkpoint-000000000000.delete-99").mkdir()
    summary = recipe_module("gail").main([*args, "total_frames=256", "resume=true"])
    assert summary["env_steps_this_session"] == 256  # started from scratch, no "No checkpoint was found"
    assert not [p for p in ckpt_dir.iterdir() if p.name.startswith(".")]


def test_orphaned_backup_of_an_interrupted_publish_is_restored(tmp_path):
    from torchrl_irl.trainers.rundir import clean_checkpoint_leftovers

    (tmp_path / ".checkpoint-000000000256.backup-abc").mkdir()
    (tmp_path / ".checkpoint-000000000256.backup-abc" / "manifest.json").write_text("{}")
    clean_checkpoint_leftovers(tmp_path)
    assert (tmp_path / "checkpoint-000000000256" / "manifest.json").is_file()


def test_resume_with_every_checkpoint_corrupted_is_a_loud_error(gail_run, tmp_path, recipe_module):
    log_dir, args = gail_run(tmp_path)
    run_dir = log_dir / "gail_Pendulum-v1_seed0"
    for ckpt in _checkpoints(run_dir):
        _corrupt_flip(ckpt, tmp_path)
    with pytest.raises(IntegrityError, match="no intact checkpoint.*overwrite=true"):
        recipe_module("gail").main([*args, "total_frames=768", "resume=true"])
    assert len(_checkpoints(run_dir)) == 2  # nothing moved or deleted


def test_plain_data_pickles_are_told_from_code(tmp_path):
    import pickle

    from tests.reliability._payload import _Payload
    from torchrl_irl.integrity import is_plain_data_pickle

    plain, code, garbage = tmp_path / "plain.pkl", tmp_path / "code.pkl", tmp_path / "garbage.pkl"
    plain.write_bytes(pickle.dumps({"version": 1, "capacity": 0, "queue": (), "x": [1.5, "a", b"b", None]}))
    code.write_bytes(pickle.dumps(_Payload(tmp_path / "MARKER")))
    garbage.write_bytes(b"\x80\x04not a pickle")
    assert is_plain_data_pickle(plain)
    assert not is_plain_data_pickle(code) and not is_plain_data_pickle(garbage)
    assert not (tmp_path / "MARKER").exists()


def test_payload_in_a_replay_buffer_checkpoint_is_refused(tmp_path):
    """A replay buffer checkpoint holds no pickle at all (rows as memmaps, the rest JSON); a payload planted where
    TorchRL's dump keeps its prefetch.pkl is refused before any loader runs."""
    import pickle

    from tensordict import TensorDict
    from torchrl.checkpoint import Checkpoint, CheckpointError
    from torchrl.data import LazyTensorStorage, ReplayBuffer

    from tests.reliability._payload import _Payload
    from torchrl_irl.trainers.rundir import VerifiedAdapter, verify_checkpoint

    rb = ReplayBuffer(storage=LazyTensorStorage(10), batch_size=2)
    rb.extend(TensorDict({"a": torch.randn(4, 2)}, [4]))
    ckpt = Checkpoint()
    ckpt.register("replay_buffer", rb, adapter=VerifiedAdapter.for_component(rb))
    path = ckpt.save(tmp_path / "checkpoint-000000000001")
    verify_checkpoint(path)  # the genuine checkpoint passes
    assert not [p for p in path.rglob("*") if p.suffix in (".pkl", ".pickle", ".pt", ".t")]
    (comp,) = path.glob("components/*-replay_buffer")
    (comp / "prefetch.pkl").write_bytes(pickle.dumps(_Payload(tmp_path / "MARKER")))
    with pytest.raises(IntegrityError, match="refusing pickled content.*prefetch.pkl"):
        verify_checkpoint(path)
    fresh = ReplayBuffer(storage=LazyTensorStorage(10), batch_size=2)
    restore = Checkpoint()
    restore.register("replay_buffer", fresh, adapter=VerifiedAdapter.for_component(fresh))
    with pytest.raises(CheckpointError, match="refusing pickled content"):  # TorchRL wraps the adapter's error
        restore.load(path)
    assert not (tmp_path / "MARKER").exists()
