"""Predictions in the ScanNet benchmark layout, and their evaluation against ground-truth scenes, or the
benchmark's ground-truth `<scene>.txt` files (one `semantic * 1000 + instance` a vertex).

  <dir>/<scene>.txt                      one line per instance:
                                         `predicted_masks/<scene>_<k>.txt <label_id> <confidence>`
  <dir>/predicted_masks/<scene>_<k>.txt  one `0` / `1` per point, in the scene's point order

Mask files are written first and `<scene>.txt` last (atomically), so an interrupted export never
leaves an index that names missing masks. Confidences are written with full float precision, so
evaluating the files gives exactly the numbers of evaluating the same masks in memory.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

from src.core.atomic import write_text
from src.data.loaders.scannet import read_scannet_gt_txt
from src.data.loaders.scans import LABEL_MAP, expand_sources, load_scan, scan_sources
from src.data.scannet_ids import SCANNET_INSTANCE_IDS
from src.data.scene import Scene
from src.core.errors import GrabsError
from src.core.paths import inside, scene_file
from src.evaluation.metrics import InstanceEvaluator

MASK_DIR = "predicted_masks"


def write_scannet_predictions(out_dir: str | Path, scene_id: str, masks: np.ndarray, scores: np.ndarray,
                              label_id: int) -> Path:
    """masks (K, N) bool, scores (K,) -> `<out_dir>/<scene_id>.txt` (returned) and K mask files."""
    out_dir = Path(out_dir)
    index = scene_file(out_dir, scene_id, ".txt")          # the id names files: one plain name
    masks, scores = np.asarray(masks, dtype=bool), np.asarray(scores, dtype=np.float64)
    if masks.ndim != 2 or scores.shape != (masks.shape[0],):
        raise GrabsError(f"scene {scene_id}: masks {masks.shape} and scores {scores.shape} must be (K, N) and (K,)")
    if not np.isfinite(scores).all():
        raise GrabsError(f"scene {scene_id}: scores contain NaN or infinite values")
    (out_dir / MASK_DIR).mkdir(parents=True, exist_ok=True)
    lines = []
    for k, (mask, score) in enumerate(zip(masks, scores)):
        rel = f"{MASK_DIR}/{scene_id}_{k}.txt"
        body = np.empty((len(mask), 2), dtype=np.uint8)  # "0\n" / "1\n" per point
        body[:, 0], body[:, 1] = mask.astype(np.uint8) + ord("0"), ord("\n")
        (out_dir / rel).write_bytes(body.tobytes())
        lines.append(f"{rel} {int(label_id)} {float(score)!r}\n")  # repr: the float round-trips exactly
    write_text(index, "".join(lines))
    return index


def _read_mask(path: Path, n_points: int, where: str) -> np.ndarray:
    """One mask file -> (N,) bool; wrong length or a value other than 0/1 raises GrabsError."""
    if not path.is_file():
        raise GrabsError(f"{where}: mask file not found: {path}")
    try:
        tokens = path.read_bytes().split()
    except OSError as exc:
        raise GrabsError(f"{path}: unreadable mask file ({exc})") from None
    if len(tokens) != n_points:
        raise GrabsError(f"{path}: {len(tokens)} lines, but the scene has {n_points} points")
    values = np.asarray(tokens)
    one, zero = values == b"1", values == b"0"
    bad = np.flatnonzero(~(one | zero))
    if len(bad):
        raise GrabsError(f"{path}:{bad[0] + 1}: expected 0 or 1, got {values[bad[0]].decode(errors='replace')!r}")
    return one


def read_scannet_predictions(pred_dir: str | Path, scene_id: str, n_points: int
                             ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """`<pred_dir>/<scene_id>.txt` and its mask files -> masks (K, N) bool, scores (K,) float64,
    label ids (K,) int64. Mask paths are relative to `pred_dir` and stay inside it (an absolute path or
    one leading out of it is a GrabsError: an index may not name any file on the machine)."""
    pred_dir = Path(pred_dir)
    index = pred_dir / f"{scene_id}.txt"
    if not index.is_file():
        raise GrabsError(f"no predictions for scene {scene_id}: {index} not found")
    masks, scores, labels = [], [], []
    for line_no, line in enumerate(index.read_text().splitlines(), start=1):
        if not line.strip():
            continue
        fields = line.split()
        where = f"{index}:{line_no}"
        if len(fields) != 3:
            raise GrabsError(f"{where}: expected '<mask file> <label_id> <confidence>', got {line.strip()!r}")
        try:
            label, score = int(fields[1]), float(fields[2])
        except ValueError:
            raise GrabsError(f"{where}: label_id must be an integer and confidence a number, got {line.strip()!r}") from None
        if not np.isfinite(score):
            raise GrabsError(f"{where}: confidence {fields[2]!r} is not finite")
        masks.append(_read_mask(inside(pred_dir, fields[0], f"{where}: mask file"), n_points, where))
        scores.append(score)
        labels.append(label)
    masks_arr = np.stack(masks) if masks else np.zeros((0, n_points), dtype=bool)
    return masks_arr, np.asarray(scores, dtype=np.float64), np.asarray(labels, dtype=np.int64)


def prediction_scenes(pred_dir: str | Path) -> list[str]:
    """Scene ids of a prediction folder (its `<scene>.txt` files, sorted)."""
    pred_dir = Path(pred_dir)
    if not pred_dir.is_dir():
        raise GrabsError(f"prediction folder not found: {pred_dir}")
    scenes = sorted(p.stem for p in pred_dir.glob("*.txt") if p.is_file())
    if not scenes:
        raise GrabsError(f"{pred_dir}: no <scene>.txt prediction files (ScanNet benchmark layout)")
    return scenes


def gt_sources(gt_dir: str | Path) -> dict[str, Path]:
    """Scene id -> source of every scan in a GT folder (`src/data/loaders/scans.py`: room `.npz` files,
    VoteNet `_vert.npy` scans, ScanNet and S3DIS scene folders, ...), or, in a folder of no scans, of
    every `<scene>.txt` (the benchmark's ground truth, `read_scannet_gt_txt`)."""
    gt_dir = Path(gt_dir)
    if gt_dir.is_dir() and expand_sources([gt_dir]) == [gt_dir]:          # no scans in it
        txt = {p.stem: p for p in sorted(gt_dir.glob("*.txt")) if p.is_file()}
        if not txt:
            raise GrabsError(f"{gt_dir}: no ground truth (room .npz, .ply, *_vert.npy, ScanNet or S3DIS scene "
                             "folders, or the benchmark's <scene>.txt files)")
        return txt
    return scan_sources(gt_dir)


def gt_labels(source: Path, label_map: Path | None) -> tuple[np.ndarray, np.ndarray]:
    """One GT source (`gt_sources`) -> instance (N,), semantic (N,) over its vertices."""
    if source.suffix == ".txt":
        return read_scannet_gt_txt(source)
    gt: Scene = load_scan(source, label_map)
    return gt.instance, gt.semantic


def _label_map(gt_dir: Path, label_map: str | Path | None) -> Path | None:
    if label_map is not None:
        return Path(label_map)
    found = [p / LABEL_MAP for p in (gt_dir, gt_dir.parent) if (p / LABEL_MAP).is_file()]
    return found[0] if found else None


def parse_class_ids(text: str | None) -> tuple[int, ...] | None:
    """`--classes`: None -> None (every instance); `scannet18` -> the benchmark's 18 NYU40 ids; `3,5,7` -> (3, 5, 7)."""
    if text is None:
        return None
    if text.strip().lower() == "scannet18":
        return SCANNET_INSTANCE_IDS
    try:
        ids = tuple(int(t) for t in text.split(",") if t.strip())
    except ValueError:
        raise GrabsError(f"--classes {text!r}: expected `scannet18` or comma-separated integer ids") from None
    if not ids:
        raise GrabsError(f"--classes {text!r}: no class id given")
    return ids


def evaluate_prediction_folder(pred_dir: str | Path, gt_dir: str | Path, chair_id: int | None = None,
                               min_points: int = 100, match_labels: bool = False,
                               label_map: str | Path | None = None, class_ids=None) -> dict:
    """Evaluate every scene of a ScanNet-format folder against the GT scene with the same id.

    chair_id None: class agnostic (all instances, semantic 0 = walls/floor void; with `class_ids`, only
    instances of those semantic ids, pooled, the rest void); else chair mode (non-chair GT void). Every prediction counts for the evaluated class (docs/design.md §4), unless
    `match_labels` keeps only those whose label_id is `chair_id` (the ScanNet script's behaviour).
    A ground-truth scene without a `<scene>.txt` counts as one with no detections (its instances are
    all missed), as the benchmark counts it; the table says how many. Returns
    InstanceEvaluator.compute() plus split, scenes (every GT scene), mode and gt_without_predictions."""
    if match_labels and chair_id is None:
        raise GrabsError("--match-labels needs --chair-id (class-agnostic evaluation ignores label ids)")
    scenes = prediction_scenes(pred_dir)
    sources = gt_sources(gt_dir)
    missing = [s for s in scenes if s not in sources]
    if missing:
        raise GrabsError(f"{len(missing)} predicted scene(s) have no ground truth in {gt_dir}: {', '.join(missing[:3])}")
    lmap = _label_map(Path(gt_dir), label_map)
    if chair_id is not None and class_ids is not None:
        raise GrabsError("--chair-id and --classes exclude each other (chair mode is --classes <chair id>)")
    if chair_id is not None:
        class_ids = (int(chair_id),)
    evaluator = InstanceEvaluator(class_ids=class_ids, min_points=min_points,
                                  void_semantic_ids=(0,) if class_ids is None else ())
    for scene_id in sorted(sources):
        instance, semantic = gt_labels(sources[scene_id], lmap)
        if scene_id in scenes:
            masks, scores, labels = read_scannet_predictions(pred_dir, scene_id, len(instance))
        else:                                                    # no detections
            masks, scores, labels = np.zeros((0, len(instance)), bool), np.zeros(0), np.zeros(0, np.int64)
        if match_labels:
            masks, scores = masks[labels == int(chair_id)], scores[labels == int(chair_id)]
        evaluator.add(masks, scores, instance, semantic)
    result = evaluator.compute()
    result.update(split=Path(gt_dir).name, scenes=len(sources), gt_without_predictions=len(sources) - len(scenes),
                  mode="class-agnostic" if class_ids is None else f"classes {list(class_ids)}")
    return result
