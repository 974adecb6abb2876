"""The segmentation side on the config's `device` and `amp`: a clear error without CUDA, and (on a
machine with a GPU, `-m gpu`) one training step and one inference on cuda."""
import math
import subprocess
import sys

import numpy as np
import pytest
import torch
from omegaconf import read_write

from src.core.config import load_config
from src.core.device import CPU, module_device, to_device
from src.core.errors import GrabsError
from segmentation.bundle import load_seg_bundle
from src.segment import main as segment_main

no_cuda = pytest.mark.skipif(torch.cuda.is_available(), reason="this machine has CUDA")
needs_cuda = pytest.mark.skipif(not torch.cuda.is_available(), reason="needs a CUDA GPU")


@pytest.fixture(scope="module")
def cache(smoke_rooms_cache):
    return smoke_rooms_cache  # tests/conftest.py


def _cfg(tmp_path, cache, *extra):
    return load_config(["experiment=smoke", f"data.cache_dir={cache}", f"run.root={tmp_path}", "run.name=r",
                        "seg.targets=gt", "seg.epochs=1", "run.progress=false", *extra])


@no_cuda
def test_cuda_without_a_gpu_is_a_one_line_error(tmp_path):
    # the device is checked before the bundle is read: the message names the device, not the file
    with pytest.raises(GrabsError, match=r"device='cuda' but this torch build sees no CUDA GPU"):
        load_seg_bundle(tmp_path / "nope.pt", device="cuda")
    with pytest.raises(GrabsError, match=r"device='cuda:1'"):
        segment_main([str(tmp_path / "room.npz"), "--ckpt", str(tmp_path / "nope.pt"), "--out", str(tmp_path / "o"),
                      "--device", "cuda:1", "--no-progress"])
    with pytest.raises(GrabsError, match=r"device='tpu' is not"):
        load_seg_bundle(tmp_path / "nope.pt", device="tpu")
    res = subprocess.run([sys.executable, "-m", "src.segment", str(tmp_path / "room.npz"), "--ckpt",
                          str(tmp_path / "nope.pt"), "--out", str(tmp_path / "o"), "--device", "cuda"],
                         capture_output=True, text=True)
    assert res.returncode == 2 and res.stderr.count("\n") == 1 and "device='cuda'" in res.stderr


@no_cuda
def test_seg_training_on_cuda_without_a_gpu_fails_before_training(cache, tmp_path):
    from src.stages.seg import SegTrainer

    with pytest.raises(GrabsError, match=r"device='cuda'"):
        SegTrainer(_cfg(tmp_path, cache, "device=cuda"), tmp_path / "r")


def test_bundle_loads_on_the_cpu_by_default(cache, tmp_path):
    from segmentation.build import build_model
    from segmentation.bundle import write_seg_bundle

    cfg = _cfg(tmp_path, cache)
    torch.manual_seed(0)
    path = write_seg_bundle(tmp_path / "seg.pt", cfg, build_model(cfg.seg, cfg.data), "gt")
    assert module_device(load_seg_bundle(path)[0]) == CPU
    assert module_device(load_seg_bundle(path, device=CPU)[0]) == CPU


@pytest.mark.gpu
@needs_cuda
@pytest.mark.parametrize("amp", ["off", "bf16", "fp16"])
def test_train_step_and_inference_on_cuda(cache, tmp_path, amp):
    from src.masks.buffer import PseudoMaskBuffer
    from segmentation.build import build_backbone
    from src.data.datasets import iter_scenes
    from src.rl.joint import JointSegmentation
    from src.stages.seg import SegTrainer, gt_instance_masks

    cfg = _cfg(tmp_path, cache, "device=cuda")
    with read_write(cfg):    # set here: the default file's bare `amp: off` is a bool to the override check
        cfg.amp = amp
    trainer = SegTrainer(cfg, tmp_path / "r")
    assert module_device(trainer.model).type == "cuda"
    summary = trainer.train()                                   # one epoch: one step at the smoke batch size
    assert math.isfinite(summary["loss"])
    assert all(p.is_cuda and torch.isfinite(p).all() for p in trainer.model.parameters())

    # the bundle (weights saved from the GPU) loads onto cuda and onto the CPU
    model, _ = load_seg_bundle(trainer.bundle(), device="cuda")
    assert module_device(model).type == "cuda"
    points = torch.from_numpy(trainer.scenes[0].points)
    masks, scores = model.segment(to_device(points, module_device(model)))
    assert masks.is_cuda and scores.is_cuda and masks.shape[1] == len(points) and torch.isfinite(scores).all()
    cpu_model, _ = load_seg_bundle(trainer.bundle())
    assert module_device(cpu_model) == CPU and cpu_model.segment(points)[0].shape[1] == len(points)

    # joint mode: a backbone built on the CPU ends up on cuda with the head, and a step trains
    buffer = PseudoMaskBuffer(tmp_path / "pm")
    scenes = list(iter_scenes(cfg.data, "train", 0))
    for scene in scenes:
        for mask in gt_instance_masks(scene):
            buffer.add(scene.scene_id, scene.num_points, np.flatnonzero(mask), 9.0, 0)
    buffer.flush()
    backbone = build_backbone(cfg.seg.backbone)
    joint = JointSegmentation(cfg, backbone, buffer.reader(), np.random.default_rng(0))
    for scene in scenes:
        joint.remember(scene)
    assert module_device(backbone).type == "cuda" and module_device(joint.model.head).type == "cuda"
    assert math.isfinite(joint.step()["seg_loss"])
    buffer.close()
