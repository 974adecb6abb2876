"""The pseudo-mask store: positive candidate masks of the discovery agent, merged per scene.

Written by `python -m src.train rl`, read by `python -m src.train seg` (also while RL runs).

On-disk format (version 1), a folder:

    format.json            {"format": "grabs-pseudo-masks", "version": 1}
    scenes/<scene_id>.npz  one file per scene that has at least one mask:
        bits      (K, ceil(N / 8)) uint8   np.packbits of the K masks over the scene's N points
        n_points  ()  int64                N
        scores    (K,) float32             10 - Chamfer of the verdict that produced the mask
        version   ()  int64                incremented on every rewrite of this scene

Every scene file is replaced atomically (written beside, then renamed), so a reader never sees
a half-written file and a crash loses at most the mask being added. Merging (docs/design.md §3,
thresholds `rl.masks`): a new mask with IoU >= 0.5 against a stored one keeps only the higher-scoring
of the two; a mask more than 80% contained in another is dropped.
"""
from __future__ import annotations

import json
import re
from pathlib import Path

import numpy as np

from src.core.atomic import save_npz, write_json
from src.core.errors import GrabsError

STORE_FORMAT, STORE_VERSION = "grabs-pseudo-masks", 1
_SAFE_ID = re.compile(r"^[A-Za-z0-9_.\-]+$")


def merge_mask(masks: np.ndarray, scores: np.ndarray, mask: np.ndarray, score: float,
               iou_threshold: float = 0.5, containment: float = 0.8) -> tuple[np.ndarray, np.ndarray, bool]:
    """Merge one mask (N,) bool into masks (K, N) bool / scores (K,); returns (masks, scores, kept)."""
    mask = np.asarray(mask, dtype=bool)
    if not mask.any():
        return masks, scores, False
    inter = (masks & mask).sum(axis=1)                      # (K,)
    sizes, size = masks.sum(axis=1), int(mask.sum())
    iou = inter / np.maximum(sizes + size - inter, 1)
    same = iou >= iou_threshold
    if same.any() and score <= scores[same].max():
        return masks, scores, False
    if (inter[~same] > containment * size).any():              # the new mask lies inside another stored one
        return masks, scores, False
    if same.any():                                             # the new mask replaces the ones it beats
        masks, scores = masks[~same], scores[~same]
        inter, sizes = inter[~same], sizes[~same]
    keep = ~(inter > containment * sizes)                      # stored masks lying inside the new one
    return (np.concatenate([masks[keep], mask[None]]), np.concatenate([scores[keep], [np.float32(score)]]).astype(np.float32),
            True)


class PseudoMaskStore:
    """A pseudo-mask folder (see the module docstring); `create=True` makes it if absent.
    `merge_iou` / `containment`: the merge thresholds of `add` (`rl.masks`; the paper's 0.5 / 0.8)."""

    def __init__(self, root: str | Path, create: bool = False, merge_iou: float = 0.5, containment: float = 0.8):
        self.root = Path(root)
        if not (0.0 < float(merge_iou) <= 1.0 and 0.0 < float(containment) <= 1.0):
            raise GrabsError(f"pseudo-mask merge thresholds must lie in (0, 1], got merge_iou={merge_iou}, "
                             f"containment={containment}")
        self.merge_iou, self.containment = float(merge_iou), float(containment)
        marker = self.root / "format.json"
        if create and not marker.exists():
            (self.root / "scenes").mkdir(parents=True, exist_ok=True)
            write_json(marker, {"format": STORE_FORMAT, "version": STORE_VERSION})
        if not marker.is_file():
            raise GrabsError(f"{self.root}: not a pseudo-mask store (no format.json); run `python -m src.train rl` first")
        try:
            info = json.loads(marker.read_text())
        except json.JSONDecodeError as exc:
            raise GrabsError(f"{marker}: corrupt store marker ({exc.msg})") from None
        if info.get("format") != STORE_FORMAT or info.get("version") != STORE_VERSION:
            raise GrabsError(f"{marker}: format {info.get('format')!r} v{info.get('version')}, "
                             f"expected {STORE_FORMAT!r} v{STORE_VERSION}")

    def _path(self, scene_id: str) -> Path:
        if not _SAFE_ID.match(scene_id):
            raise GrabsError(f"scene id {scene_id!r} cannot name a file (letters, digits, '_', '-', '.')")
        return self.root / "scenes" / f"{scene_id}.npz"

    def scene_ids(self) -> list[str]:
        """Scenes holding at least one mask, sorted."""
        # names starting with "." are the atomic writer's temporary files, never a scene
        return sorted(p.stem for p in (self.root / "scenes").glob("*.npz") if not p.name.startswith("."))

    def load(self, scene_id: str) -> tuple[np.ndarray, np.ndarray]:
        """(masks (K, N) bool, scores (K,) float32); K = 0 for a scene without masks (N unknown: 0)."""
        path = self._path(scene_id)
        if not path.exists():
            return np.zeros((0, 0), dtype=bool), np.zeros(0, dtype=np.float32)
        try:
            with np.load(path) as f:
                n = int(f["n_points"])
                masks = np.unpackbits(f["bits"], axis=1, count=n).astype(bool)
                scores = f["scores"].astype(np.float32)
        except Exception as exc:  # zip, key and shape errors all mean a damaged file
            raise GrabsError(f"{path}: corrupt pseudo-mask file ({type(exc).__name__}: {exc})") from None
        if masks.shape[0] != scores.shape[0]:
            raise GrabsError(f"{path}: {masks.shape[0]} masks but {scores.shape[0]} scores")
        return masks, scores

    def add(self, scene_id: str, n_points: int, mask: np.ndarray, score: float) -> bool:
        """Merge one mask (N,) bool (or point indices) into the scene; True if it was kept."""
        mask = np.asarray(mask)
        if mask.dtype != bool:
            indices = mask.astype(np.int64)
            if indices.size and (indices.min() < 0 or indices.max() >= n_points):
                raise GrabsError(f"scene {scene_id}: mask indices outside [0, {n_points})")
            mask = np.zeros(n_points, dtype=bool)
            mask[indices] = True
        if mask.shape != (n_points,):
            raise GrabsError(f"scene {scene_id}: mask has shape {mask.shape}, expected ({n_points},)")
        masks, scores = self.load(scene_id)
        if len(scores) and masks.shape[1] != n_points:
            raise GrabsError(f"scene {scene_id}: stored masks cover {masks.shape[1]} points, the new one {n_points}")
        if not len(scores):
            masks = np.zeros((0, n_points), dtype=bool)
        masks, scores, kept = merge_mask(masks, scores, mask, float(score), self.merge_iou, self.containment)
        if kept:
            path = self._path(scene_id)
            version = 0
            if path.exists():
                with np.load(path) as f:
                    version = int(f["version"]) + 1
            save_npz(path, bits=np.packbits(masks, axis=1), n_points=np.int64(n_points), scores=scores,
                     version=np.int64(version))
        return kept

    def count(self) -> int:
        """Masks over all scenes."""
        return sum(len(self.load(s)[1]) for s in self.scene_ids())
