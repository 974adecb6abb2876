"""The Python API: segment a point cloud, or scan files, with a trained model.

    from src import segment, segment_files

    masks, scores = segment(points)                     # points (N, 3) -> masks (K, N) bool, scores (K,)
    for scene, result in segment_files(["room.npz", "scans/"], ckpt="runs/<seg run>"):
        print(scene.scene_id, len(result.scores))

The model is the shipped `weights/seg_synthetic.pt` unless `ckpt` names a bundle (or its run
directory); each (bundle, device, inference options) is loaded once and kept for later calls. torch
and the networks are imported on the first call, not by `import src`. Bad input raises a one-line
`GrabsError` (src/core/errors.py).
"""
from __future__ import annotations

from functools import lru_cache
from pathlib import Path
from typing import Iterable, Iterator, NamedTuple

import numpy as np

from src.core.config import repo_path
from src.core.errors import GrabsError
from src.data.scene import Scene

SHIPPED_SEG = "weights/seg_synthetic.pt"   # found from the working directory, the repository or the installed package


class Segmentation(NamedTuple):
    """One scene's prediction; unpacks as `masks, scores = ...`."""

    masks: np.ndarray    # (K, N) bool, best first
    scores: np.ndarray   # (K,) float32, descending


def shipped_seg_weights() -> Path:
    """The shipped segmentation bundle; a one-line GrabsError naming where to get it when absent."""
    path = repo_path(SHIPPED_SEG)
    if not path.is_file():
        raise GrabsError(f"the shipped model {SHIPPED_SEG} is not in this install: take it from the weights/ "
                         "folder of the GrabS repository and pass its path as ckpt (--ckpt)")
    return path


@lru_cache(maxsize=4)
def _cached_model(path: str, modified_ns: int, device: str, inference: tuple):
    from segmentation.bundle import load_seg_bundle

    return load_seg_bundle(path, device, dict(inference))


def load_model(ckpt: str | Path | None = None, device: str | None = None, inference: dict | None = None):
    """A segmentation bundle (default: the shipped one) -> (model in eval mode on `device`, payload),
    loaded once per (file and its modification time, device, `inference` options)."""
    from segmentation.bundle import seg_bundle_path
    from src.core.device import CPU, resolve_device

    device = resolve_device(CPU if device is None else device)   # a missing GPU: one line, before the file is read
    path = seg_bundle_path(shipped_seg_weights() if ckpt is None else ckpt)
    if not path.is_file():
        raise GrabsError(f"checkpoint not found: {path}")
    return _cached_model(str(path.resolve()), path.stat().st_mtime_ns, str(device),
                         tuple(sorted((inference or {}).items())))


def run_model(model, scene: Scene, seed: int = 0) -> Segmentation:
    """A loaded model on a scene's points (N, 3) (and its colours, for a model that reads them) -> its
    Segmentation, with torch's seed set first."""
    import torch

    from src.core.device import to_numpy

    torch.manual_seed(seed)
    masks, scores = model.segment_scene(scene)
    return Segmentation(to_numpy(masks).astype(bool), to_numpy(scores).astype(np.float32))


def as_scene(points, colors=None, scene_id: str = "points") -> Scene:
    """Array-likes points (N, 3) and optional colours (N, 3) -> an unlabelled Scene (checked: finite,
    non-empty, matching shapes); a one-line GrabsError otherwise."""
    try:
        points = np.asarray(points, dtype=np.float32)
        colors = None if colors is None else np.asarray(colors, dtype=np.float32)
    except (TypeError, ValueError) as exc:
        raise GrabsError(f"{scene_id}: points and colours must be numeric arrays ({exc})") from None
    zeros = np.zeros(len(points) if points.ndim else 0, np.int32)
    return Scene(scene_id, points, zeros, zeros.copy(), colors=colors)


def segment(points, colors=None, ckpt: str | Path | None = None, device: str | None = None,
            inference: dict | None = None, seed: int = 0) -> Segmentation:
    """Segment one point cloud into object instances.

    points: (N, 3) float array, z up, in the units the model was trained on (the shipped model:
    synthetic rooms, see examples/). colors: optional (N, 3) in [0, 1]; read by a model trained
    with them (seg.backbone.colour), which refuses points without. ckpt: a segmentation bundle or
    its run directory (default: the shipped `weights/seg_synthetic.pt`). device: cpu | cuda | cuda:N (default: the CPU).
    inference: `seg.inference` overrides (mask_threshold, min_points, nms_iou, piece_gap).
    seed: torch's seed before the pass.
    Returns Segmentation(masks (K, N) bool, scores (K,) float32), best first: what
    `python -m src.segment` writes for the same input.
    """
    scene = as_scene(points, colors)
    model, _ = load_model(ckpt, device, inference)
    return run_model(model, scene, seed)


def load_source(source: str | Path, label_map: str | Path | None = None) -> Scene:
    """One scan source (src/data/loaders/scans.py) -> Scene; any unreadable file is a one-line GrabsError."""
    from src.data.loaders.scans import load_scan

    try:
        return load_scan(source, label_map)
    except GrabsError:
        raise
    except Exception as exc:  # a damaged file raises whatever its reader raises
        raise GrabsError(f"{source}: unreadable ({type(exc).__name__}: {exc})") from None


def segment_files(inputs: Iterable[str | Path], ckpt: str | Path | None = None, device: str | None = None,
                  inference: dict | None = None, seed: int = 0,
                  label_map: str | Path | None = None) -> Iterator[tuple[Scene, Segmentation]]:
    """Segment scan files and folders (room .npz, .ply, VoteNet *_vert.npy, ScanNet/S3DIS scene folders,
    folders of them: src/data/loaders/scans.py) one scene at a time.

    Yields (scene, Segmentation) per scene in the CLI's order; scene.points is (N, 3) and the masks
    are (K, N) over them, scene.instance holds ground truth where the input is labelled. The model is
    loaded once, before the first file is read; a bad input raises a one-line GrabsError.
    """
    from src.data.loaders.scans import expand_sources

    model, _ = load_model(ckpt, device, inference)
    for source in expand_sources([inputs] if isinstance(inputs, (str, Path)) else inputs):
        scene = load_source(source, label_map)
        yield scene, run_model(model, scene, seed)
