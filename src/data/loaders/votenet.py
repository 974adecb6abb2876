"""VoteNet's preprocessing of ScanNet v2 (`scannet/scannet_train_detection_data/` of VoteNet-derived repos).

Per scene, beside each other in one folder:
  <scene>_vert.npy       (N, 6) float32: xyz in metres (z up, axis-aligned), RGB 0-255
  <scene>_ins_label.npy  (N,) uint32 instance ids, 0 = unannotated          (optional)
  <scene>_sem_label.npy  (N,) uint32 NYU40 ids                              (optional)
A scene without the label files loads unlabelled (instance and semantic 0): labels are only ever
read by the evaluation.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

from src.core.errors import GrabsError
from src.data.scene import Scene

VERT_SUFFIX = "_vert.npy"


def votenet_scene_id(path: Path) -> str:
    """`<dir>/scene0000_00_vert.npy` -> `scene0000_00`."""
    return path.name[: -len(VERT_SUFFIX)]


def _read_npy(path: Path, what: str) -> np.ndarray:
    try:
        return np.load(path, allow_pickle=False)
    except Exception as exc:  # numpy raises many kinds for a damaged file
        raise GrabsError(f"{path}: not a readable {what} .npy ({type(exc).__name__}: {exc})") from None


def _read_labels(path: Path, n: int) -> np.ndarray | None:
    if not path.is_file():
        return None
    labels = _read_npy(path, "label")
    if labels.shape != (n,) or not np.issubdtype(labels.dtype, np.integer):
        raise GrabsError(f"{path}: labels of shape {labels.shape} and dtype {labels.dtype}, expected ({n},) integers")
    if n and (labels.min() < 0 or labels.max() > np.iinfo(np.int32).max):
        raise GrabsError(f"{path}: label ids outside 0..{np.iinfo(np.int32).max}")
    return labels.astype(np.int32)


def load_votenet_scene(vert_path: str | Path) -> Scene:
    """`<scene>_vert.npy` (and its label files where present) -> `Scene` with colours in [0, 1]."""
    vert_path = Path(vert_path)
    if not vert_path.is_file():
        raise GrabsError(f"scan not found: {vert_path}")
    vert = _read_npy(vert_path, "VoteNet vertex")
    if vert.ndim != 2 or vert.shape[1] not in (3, 6):
        raise GrabsError(f"{vert_path}: vertices of shape {vert.shape}, expected (N, 6) xyz + RGB (or (N, 3))")
    scene_id = votenet_scene_id(vert_path)
    points = vert[:, :3].astype(np.float32)
    colors = None
    if vert.shape[1] == 6:
        rgb = vert[:, 3:6].astype(np.float32)
        colors = np.clip(rgb / 255.0 if rgb.max(initial=0.0) > 1.0 else rgb, 0.0, 1.0)
    stem = vert_path.parent / scene_id
    instance = _read_labels(Path(f"{stem}_ins_label.npy"), len(points))
    semantic = _read_labels(Path(f"{stem}_sem_label.npy"), len(points))
    if (instance is None) != (semantic is None):
        raise GrabsError(f"{vert_path}: one of {scene_id}_ins_label.npy / _sem_label.npy is missing (give both or neither)")
    zeros = np.zeros(len(points), np.int32)
    return Scene(scene_id, points, zeros if instance is None else instance, zeros if semantic is None else semantic,
                 colors=colors, meta={"source": "votenet", "path": str(vert_path), "labelled": instance is not None})
