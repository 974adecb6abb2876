"""Pseudo masks merged per scene: the on-disk format, the merge rule, and the read side.

One folder holds the pseudo-mask replay buffer of a run (`src/masks/buffer.py`, the only
writer: `train rl`, and the random-containers baseline). Training reads its merged masks through
`PseudoMaskStore`, a torchrl `ReplayBuffer` with one item per scene (`train seg`, the joint mode;
also while RL runs).

On-disk format (version 1) of the merged masks:

    format.json            {"format": "grabs-pseudo-masks", "version": 1}
    scenes/<scene_id>.npz  one file per scene that has at least one mask:
        bits      (K, ceil(N / 8)) uint8   np.packbits of the K masks over the scene's N points
        n_points  ()  int64                N
        scores    (K,) float32             10 - Chamfer of the verdict that produced the mask
        hits      (K,) int32               positives that found the mask: the one that produced it, those
                                           it replaced and every later one merged into it (IoU >= 0.5 and
                                           no higher score); a file without this key reads as 1 each
        version   ()  int64                incremented on every rewrite of this scene

Every scene file is replaced atomically (written beside, then renamed), so a reader never sees
a half-written file. Merging (docs/design.md §3, thresholds `rl.masks`): a new mask with IoU >=
0.5 against a stored one keeps only the higher-scoring of the two; a mask more than 80% contained
in another is dropped. A reader may keep only the masks found at least `min_hits` times
(`rl.masks.min_hits`, our option; 1, the paper's, keeps all).
"""
from __future__ import annotations

import json
import re
from pathlib import Path

import numpy as np
from torchrl.data import ListStorage, ReplayBuffer

from src.core.atomic import write_json
from src.core.errors import GrabsError

STORE_FORMAT, STORE_VERSION = "grabs-pseudo-masks", 1
_SAFE_ID = re.compile(r"^[A-Za-z0-9_.\-]+$")


def check_thresholds(merge_iou: float, containment: float) -> tuple[float, float]:
    if not (0.0 < float(merge_iou) <= 1.0 and 0.0 < float(containment) <= 1.0):
        raise GrabsError(f"pseudo-mask merge thresholds must lie in (0, 1], got merge_iou={merge_iou}, "
                         f"containment={containment}")
    return float(merge_iou), float(containment)


def open_folder(root: str | Path, create: bool = False) -> Path:
    """Check (or with `create`, make) a pseudo-mask folder's format marker; returns the root."""
    root = Path(root)
    marker = root / "format.json"
    if create and not marker.exists():
        (root / "scenes").mkdir(parents=True, exist_ok=True)
        write_json(marker, {"format": STORE_FORMAT, "version": STORE_VERSION})
    if not marker.is_file():
        raise GrabsError(f"{root}: not a pseudo-mask store (no format.json); run `python -m src.train rl` first")
    try:
        info = json.loads(marker.read_text())
    except json.JSONDecodeError as exc:
        raise GrabsError(f"{marker}: corrupt store marker ({exc.msg})") from None
    if info.get("format") != STORE_FORMAT or info.get("version") != STORE_VERSION:
        raise GrabsError(f"{marker}: format {info.get('format')!r} v{info.get('version')}, "
                         f"expected {STORE_FORMAT!r} v{STORE_VERSION}")
    return root


def scene_path(root: Path, scene_id: str) -> Path:
    if not _SAFE_ID.match(scene_id):
        raise GrabsError(f"scene id {scene_id!r} cannot name a file (letters, digits, '_', '-', '.')")
    return Path(root) / "scenes" / f"{scene_id}.npz"


def stored_scene_ids(root: Path) -> list[str]:
    """Scenes holding at least one mask, sorted."""
    # names starting with "." are the atomic writer's temporary files, never a scene
    return sorted(p.stem for p in (Path(root) / "scenes").glob("*.npz") if not p.name.startswith("."))


def read_scene(path: Path) -> tuple[np.ndarray, np.ndarray, np.ndarray, int, int]:
    """One scene file -> (bits (K, ceil(N/8)) uint8, scores (K,) float32, hits (K,) int32, N, version);
    K = 0, N = 0 and version -1 when absent."""
    if not path.exists():
        return np.zeros((0, 0), np.uint8), np.zeros(0, np.float32), np.zeros(0, np.int32), 0, -1
    try:
        with np.load(path) as f:
            bits, n, scores = f["bits"], int(f["n_points"]), f["scores"].astype(np.float32)
            hits = f["hits"].astype(np.int32) if "hits" in f.files else np.ones(len(scores), np.int32)
            version = int(f["version"])
    except Exception as exc:  # zip, key and shape errors all mean a damaged file
        raise GrabsError(f"{path}: corrupt pseudo-mask file ({type(exc).__name__}: {exc})") from None
    if (bits.ndim != 2 or bits.shape[0] != scores.shape[0] or hits.shape != scores.shape
            or (len(bits) and bits.shape[1] != (n + 7) // 8)):
        raise GrabsError(f"{path}: {bits.shape[0]} packed masks of {bits.shape[1:]} bytes, {scores.shape[0]} scores, "
                         f"{hits.shape[0]} hit counts, {n} points")
    return bits, scores, hits, n, version


def unpack(bits: np.ndarray, n_points: int) -> np.ndarray:
    """(K, ceil(N/8)) uint8 -> (K, N) bool."""
    return np.unpackbits(bits, axis=1, count=n_points).astype(bool) if len(bits) else np.zeros((0, n_points), bool)


def merge_mask(masks: np.ndarray, scores: np.ndarray, hits: np.ndarray, mask: np.ndarray, score: float,
               iou_threshold: float = 0.5, containment: float = 0.8) -> tuple[np.ndarray, np.ndarray, np.ndarray, bool]:
    """Merge one mask (N,) bool into masks (K, N) bool / scores (K,) / hits (K,) int32; returns
    (masks, scores, hits, kept). A new mask matching stored ones (IoU >= `iou_threshold`) either
    adds one hit to each of them (its score is not higher) or replaces them, inheriting their hits."""
    mask = np.asarray(mask, dtype=bool)
    if not mask.any():
        return masks, scores, hits, False
    inter = (masks & mask).sum(axis=1)                      # (K,)
    sizes, size = masks.sum(axis=1), int(mask.sum())
    iou = inter / np.maximum(sizes + size - inter, 1)
    same = iou >= iou_threshold
    if same.any() and score <= scores[same].max():
        return masks, scores, (hits + same).astype(np.int32), False
    if (inter[~same] > containment * size).any():              # the new mask lies inside another stored one
        return masks, scores, hits, False
    new_hits = 1 + int(hits[same].sum())
    if same.any():                                             # the new mask replaces the ones it beats
        masks, scores, hits = masks[~same], scores[~same], hits[~same]
        inter, sizes = inter[~same], sizes[~same]
    keep = ~(inter > containment * sizes)                      # stored masks lying inside the new one
    return (np.concatenate([masks[keep], mask[None]]), np.concatenate([scores[keep], [np.float32(score)]]).astype(np.float32),
            np.concatenate([hits[keep], [new_hits]]).astype(np.int32), True)


class PseudoMaskStore:
    """The merged masks of a pseudo-mask folder, read side: a torchrl `ReplayBuffer` over a
    `ListStorage` holding one item per scene ({"scene_id", "bits", "n_points", "scores", "hits"}, masks
    kept packed). It takes no lock and reads only whole, atomically replaced scene files, so it may run
    while RL writes; `refresh()` picks up what was flushed since. With `min_hits` > 1 it holds only
    the masks found at least that many times (a scene left with none is not held)."""

    def __init__(self, root: str | Path, min_hits: int = 1):
        if int(min_hits) != min_hits or min_hits < 1:
            raise GrabsError(f"rl.masks.min_hits must be an integer >= 1, got {min_hits}")
        self.root, self.min_hits = open_folder(root), int(min_hits)
        self.buffer: ReplayBuffer | None = None
        self._slot: dict[str, int] = {}
        self._seen: dict[str, tuple[int, int]] = {}       # scene -> (mtime_ns, size) of the file read
        self.refresh()

    def refresh(self) -> int:
        """Re-read the scene files that changed; returns the number of scenes with masks."""
        ids = stored_scene_ids(self.root)
        items = {} if self.buffer is None else {sid: self.buffer[i] for sid, i in self._slot.items()}
        for sid in ids:
            path = scene_path(self.root, sid)
            try:
                stat = path.stat()
            except FileNotFoundError:                       # replaced between the listing and now: next time
                continue
            key = (stat.st_mtime_ns, stat.st_size)
            if self._seen.get(sid) != key:
                bits, scores, hits, n, _ = read_scene(path)
                found = hits >= self.min_hits
                self._seen[sid] = key
                items.pop(sid, None)
                if found.any():
                    items[sid] = {"scene_id": sid, "bits": bits[found], "n_points": n, "scores": scores[found],
                                  "hits": hits[found]}
        ids = [sid for sid in ids if sid in items]
        self.buffer = ReplayBuffer(storage=ListStorage(max_size=max(1, len(ids))), collate_fn=list)
        for sid in ids:
            self.buffer.add(items[sid])
        self._slot = {sid: i for i, sid in enumerate(ids)}
        return len(ids)

    def scene_ids(self) -> list[str]:
        """Scenes holding at least one mask (as of the last refresh), sorted."""
        return list(self._slot)

    def load(self, scene_id: str) -> tuple[np.ndarray, np.ndarray]:
        """(masks (K, N) bool, scores (K,) float32); K = 0 for a scene without masks (N unknown: 0)."""
        scene_path(self.root, scene_id)                     # rejects ids that cannot name a file
        if scene_id not in self._slot:
            return np.zeros((0, 0), dtype=bool), np.zeros(0, dtype=np.float32)
        item = self.buffer[self._slot[scene_id]]
        return unpack(item["bits"], item["n_points"]), item["scores"]

    def hits(self, scene_id: str) -> np.ndarray:
        """(K,) int32: how many positives found each of `load(scene_id)`'s masks."""
        scene_path(self.root, scene_id)
        return self.buffer[self._slot[scene_id]]["hits"] if scene_id in self._slot else np.zeros(0, np.int32)

    def sample(self, n: int) -> list[dict]:
        """`n` scene items drawn uniformly with replacement (torchrl's sampler, torch's RNG)."""
        if not self._slot:
            raise GrabsError(f"{self.root}: no scene has a pseudo mask yet")
        return self.buffer.sample(int(n))

    def count(self) -> int:
        """Masks over all scenes."""
        return sum(len(self.buffer[i]["scores"]) for i in self._slot.values())
