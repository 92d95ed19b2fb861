"""``video=true``: a rendered deterministic evaluation episode in TensorBoard (an animated GIF under Images)."""

from __future__ import annotations

import ctypes.util
import os
import subprocess
import sys

import pytest
import torch

from tests.recipes.conftest import ROOT, tb_event_files
from torchrl_irl.data import available_experts
from torchrl_irl.eval import gif_summary

CAN_RENDER = bool(os.environ.get("DISPLAY")) or ctypes.util.find_library("OSMesa") is not None


def test_gif_summary_is_an_animated_image():
    frames = torch.randint(0, 255, (5, 8, 10, 3), dtype=torch.uint8)
    summary = gif_summary("eval/video", frames)
    image = summary.value[0].image
    assert summary.value[0].tag == "eval/video" and (image.height, image.width) == (8, 10)
    assert image.encoded_image_string[:6] == b"GIF89a"
    with pytest.raises(ValueError, match=r"expected uint8 \[T, H, W, 3\]"):
        gif_summary("x", frames.float())


@pytest.mark.skipif(
    not CAN_RENDER, reason="MuJoCo cannot render here: no display and no OSMesa (apt-get install libosmesa6)"
)
@pytest.mark.skipif("HalfCheetah-v5" not in available_experts(), reason="HalfCheetah-v5 expert not shipped")
def test_gail_video_summary_is_written(tmp_path):
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    args = ["env=HalfCheetah-v5", "num_demos=2", "num_envs=2", "frames_per_batch=256", "total_frames=256"]
    args += ["hidden_sizes=[16,16]", "ppo_epochs=1", "critic_epochs=1", "cg_iters=3", "num_discriminator_updates=1"]
    args += ["discriminator_batch_size=64", "eval_interval=256", "eval_episodes=1", "final_eval_episodes=1"]
    args += ["progress=false", "num_threads=1", "video=true", "video_max_steps=20", f"log_dir={tmp_path}"]
    # a fresh process: the renderer is chosen once per process (MUJOCO_GL=osmesa without a display)
    proc = subprocess.run(
        [sys.executable, str(ROOT / "recipes" / "gail" / "train.py"), *args],
        cwd=ROOT,
        capture_output=True,
        text=True,
        check=False,
        env={**os.environ, "PYTHONPATH": str(ROOT)},
    )
    assert proc.returncode == 0, proc.stderr[-3000:]
    (events,) = tb_event_files(tmp_path / "gail_HalfCheetah-v5_seed0")
    acc = EventAccumulator(str(events), size_guidance={"images": 0})
    acc.Reload()
    assert "eval/video" in acc.Tags()["images"]
    (video,) = acc.Images("eval/video")
    assert video.encoded_image_string[:6] == b"GIF89a" and (video.height, video.width) == (96, 96)
