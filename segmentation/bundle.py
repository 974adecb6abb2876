"""The segmentation bundle, `checkpoints/seg.pt`: its format, what it holds, its save and its load.

A bundle holds plain values only (weights-only checkpoints, src/core/checkpoint.py): what the network was
trained on (`targets`: pseudo | gt), the `seg` and `data` config sections that built it, the seed and the
state dict. It is all inference needs (`python -m src.segment --ckpt`).
"""
from __future__ import annotations

from pathlib import Path

from omegaconf import DictConfig, OmegaConf

from segmentation.build import build_model
from segmentation.model import SegmentationModel
from src.core.bundle_config import bundle_errors, stored_section
from src.core.checkpoint import load_checkpoint, load_weights, save_checkpoint
from src.core.device import CPU, resolve_device, to_device
from src.core.errors import GrabsError

SEG_FORMAT = "grabs-seg"
SEG_KEYS = ("targets", "seg_cfg", "data_cfg", "seed", "model")


def seg_bundle_path(path: str | Path) -> Path:
    """A bundle file, or the run directory holding one -> the bundle file."""
    path = Path(path)
    return path / "checkpoints" / "seg.pt" if path.is_dir() else path


def read_seg_payload(path: str | Path) -> dict:
    """The bundle's raw payload (plain configs, the state dict), checked for its format and keys."""
    return load_checkpoint(seg_bundle_path(path), SEG_FORMAT, SEG_KEYS)


def write_seg_bundle(path: Path, cfg: DictConfig, model: SegmentationModel, targets: str) -> Path:
    """The segmentation bundle (`checkpoints/seg.pt`): weights and the config sections that built them."""
    return save_checkpoint(path, {
        "format": SEG_FORMAT, "version": 1, "targets": targets,
        "seg_cfg": OmegaConf.to_container(cfg.seg, resolve=True),
        "data_cfg": OmegaConf.to_container(cfg.data, resolve=True), "seed": int(cfg.seed),
        "model": model.state_dict()})


def load_seg_bundle(path: str | Path, device=None, inference: dict | None = None) -> tuple[SegmentationModel, dict]:
    """A `checkpoints/seg.pt` (or its run directory) -> (model in eval mode on `device`, payload).

    device: cpu | cuda | cuda:N or a torch.device (default CPU); checked before the file is read,
    so an absent GPU is the one-line GrabsError of `resolve_device`. The weights load onto the CPU
    and are copied to the model's device, so a bundle trained anywhere runs anywhere. `inference`:
    `seg.inference` keys (e.g. nms_iou, piece_gap) that replace the bundle's post-processing."""
    device = resolve_device(CPU if device is None else device)
    path = seg_bundle_path(path)
    payload = read_seg_payload(path)
    seg_cfg = stored_section(path, payload, "seg_cfg", "seg", ("backbone", "head", "inference"))
    data_cfg = stored_section(path, payload, "data_cfg", "data", ("kind", "segmentation"), choice_key="name")
    if inference:
        unknown = sorted(set(inference) - {"mask_threshold", "min_points", "nms_iou", "piece_gap"})
        if unknown:
            raise GrabsError(f"unknown seg.inference key(s): {', '.join(unknown)}")
        seg_cfg.inference = OmegaConf.merge(seg_cfg.inference, dict(inference))
    with bundle_errors(path):
        model = to_device(build_model(seg_cfg, data_cfg), device)
        load_weights(model, payload["model"], path, "segmentation")
    payload["path"], payload["data_cfg"] = path, OmegaConf.to_container(data_cfg)   # as checked, defaults filled in
    return model.eval(), payload
