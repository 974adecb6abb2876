"""The scene type every loader yields, its validation and its `.npz` format.

Room `.npz` files hold `points (N,3) float32`, `instance (N,) int32` (0 = background),
`semantic (N,) int32` (category id, 0 = background), optionally `colors (N,3) float32` in [0, 1]
and `superpoints (N,) int32`, and `meta`: a JSON string (seed, split, objects with classes and
poses, generation parameters and their hash).
"""
from __future__ import annotations

import json
import os
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from src.core.atomic import save_npz
from src.core.errors import GrabsError


@dataclass
class Scene:
    """A z-up point cloud in metres (synthetic rooms: object units) with optional labels."""

    scene_id: str
    points: np.ndarray                     # (N, 3) float32
    instance: np.ndarray                   # (N,) int32, 0 = unlabelled / background
    semantic: np.ndarray                   # (N,) int32, 0 = background
    colors: np.ndarray | None = None       # (N, 3) float32 in [0, 1]
    superpoints: np.ndarray | None = None  # (N,) int32 over-segmentation ids
    class_names: dict[int, str] = field(default_factory=dict)  # semantic id -> name
    meta: dict = field(default_factory=dict)

    def __post_init__(self) -> None:
        self.points = np.asarray(self.points, dtype=np.float32)
        self.instance = np.asarray(self.instance, dtype=np.int32)
        self.semantic = np.asarray(self.semantic, dtype=np.int32)
        if self.colors is not None:
            self.colors = np.asarray(self.colors, dtype=np.float32)
        if self.superpoints is not None:
            self.superpoints = np.asarray(self.superpoints, dtype=np.int32)
        validate_points(self.points, self.scene_id)
        n = len(self.points)
        for name in ("instance", "semantic", "superpoints"):
            arr = getattr(self, name)
            if arr is not None and arr.shape != (n,):
                raise GrabsError(f"scene {self.scene_id}: {name} has shape {arr.shape}, expected ({n},)")
        if self.colors is not None and self.colors.shape != (n, 3):
            raise GrabsError(f"scene {self.scene_id}: colors have shape {self.colors.shape}, expected ({n}, 3)")

    @property
    def num_points(self) -> int:
        return len(self.points)


def without_labels(scene: Scene) -> Scene:
    """The scene with instance and semantic 0 everywhere (what discovery and self-training may see)."""
    zeros = np.zeros(scene.num_points, np.int32)
    return Scene(scene.scene_id, scene.points, zeros, zeros.copy(), colors=scene.colors, superpoints=scene.superpoints,
                 meta={**scene.meta, "labels_withheld": True})


def validate_points(points: np.ndarray, what: str) -> None:
    """Raise `GrabsError` unless `points` is a non-empty, finite (N, 3) array."""
    if points.ndim != 2 or points.shape[1] != 3:
        raise GrabsError(f"{what}: points have shape {points.shape}, expected (N, 3)")
    if len(points) == 0:
        raise GrabsError(f"{what}: the point cloud is empty")
    if not np.isfinite(points).all():
        bad = int((~np.isfinite(points)).any(axis=1).sum())
        raise GrabsError(f"{what}: {bad} of {len(points)} points are NaN or infinite")


def save_scene(scene: Scene, path: str | os.PathLike) -> Path:
    """Write `scene` as a room `.npz` (atomic)."""
    arrays = {"points": scene.points, "instance": scene.instance, "semantic": scene.semantic,
              "meta": np.array(json.dumps({**scene.meta, "scene_id": scene.scene_id,
                                           "class_names": {str(k): v for k, v in scene.class_names.items()}}))}
    if scene.colors is not None:
        arrays["colors"] = scene.colors
    if scene.superpoints is not None:
        arrays["superpoints"] = scene.superpoints
    save_npz(path, **arrays)
    return Path(path)


def load_scene(path: str | os.PathLike, labels_required: bool = True) -> Scene:
    """Read a room `.npz`; a missing, corrupt or incomplete file raises `GrabsError`. With
    `labels_required=False` (a scan to segment) only `points` is needed: absent `instance` and
    `semantic` read as 0 (unlabelled)."""
    path = Path(path)
    if not path.is_file():
        raise GrabsError(f"scene file not found: {path}")
    try:
        with np.load(path, allow_pickle=False) as z:
            needed = ("points", "instance", "semantic") if labels_required else ("points",)
            missing = [k for k in needed if k not in z]
            if missing:
                raise GrabsError(f"{path}: missing array(s) {', '.join(missing)} (a room .npz needs {', '.join(needed)})")
            meta = json.loads(str(z["meta"])) if "meta" in z else {}
            points = z["points"]
            arrays = {"points": points, **{k: z[k] if k in z else np.zeros(len(points), np.int32)
                                           for k in ("instance", "semantic")}}
            colors = z["colors"] if "colors" in z else None
            superpoints = z["superpoints"] if "superpoints" in z else None
    except GrabsError:
        raise
    except Exception as exc:  # zipfile/numpy raise many kinds for a damaged file
        raise GrabsError(f"{path}: not a readable .npz room ({type(exc).__name__}: {exc})") from exc
    class_names = {int(k): v for k, v in meta.pop("class_names", {}).items()}
    scene_id = meta.pop("scene_id", path.stem)
    return Scene(scene_id, colors=colors, superpoints=superpoints, class_names=class_names, meta=meta, **arrays)
