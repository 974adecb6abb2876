"""Evaluate a segmentation network on a split with the ScanNet instance AP (src/evaluation/metrics.py).

Class-agnostic where `data.segmentation.eval_class_ids` is null (synthetic rooms: every object
instance pooled, walls and floor void), chair mode where it lists the chair id (ScanNet, S3DIS).
"""
from __future__ import annotations

import csv
import io
import time
from pathlib import Path

import numpy as np
from tqdm import tqdm

from segmentation.model import SegmentationModel
from src.core.atomic import write_json, write_text
from src.core.device import to_numpy
from src.core.paths import scene_file
from src.data.datasets import iter_scenes
from src.data.render import render_comparison
from src.data.viewer import write_view
from src.evaluation.metrics import METRIC_COLUMNS, InstanceEvaluator, format_table
from src.evaluation.prediction_outputs import masks_to_instance

def method_label(targets: str) -> str:
    """Table row name of a segmentation model trained on `targets` (pseudo | gt)."""
    return "Supervised upper bound (GT masks)" if targets == "gt" else "Segmentation branch (pseudo masks)"


def evaluator_for(data_cfg, min_points: int) -> InstanceEvaluator:
    class_ids = data_cfg.segmentation.eval_class_ids
    return InstanceEvaluator(class_ids=None if class_ids is None else list(class_ids), min_points=min_points,
                             void_semantic_ids=(0,) if class_ids is None else ())


def evaluate_model(model: SegmentationModel, data_cfg, split: str, seed: int, min_points: int = 100,
                   limit: int | None = None, progress: bool = True, pictures: Path | None = None,
                   n_pictures: int = 3) -> dict:
    """Segment every scene of `split`; returns the metrics plus timing (seconds per scene).
    With `pictures`, the first `n_pictures` scenes are drawn there as ground truth | prediction (.png, and
    the interactive .html of src/data/viewer.py).
    Each scene's points (and colours) go to the model's device; the masks and scores come back as numpy."""
    def predict(scene):
        masks, scores = model.segment_scene(scene)
        return to_numpy(masks), to_numpy(scores)

    return evaluate_predictor(predict, data_cfg, split, seed, min_points, limit, progress, pictures, n_pictures)


def evaluate_predictor(predict, data_cfg, split: str, seed: int, min_points: int = 100, limit: int | None = None,
                       progress: bool = True, pictures: Path | None = None, n_pictures: int = 3,
                       desc: str | None = None) -> dict:
    """Any method `predict(scene) -> (masks (K, N) bool, scores (K,))` (a model, a baseline) on every
    scene of `split`, by the same evaluator; returns the metrics plus seconds per scene."""
    evaluator = evaluator_for(data_cfg, min_points)
    seconds = []
    scenes = list(iter_scenes(data_cfg, split, seed, limit))
    for scene in tqdm(scenes, desc=desc or f"evaluate {split}", disable=not progress):
        t0 = time.perf_counter()
        masks, scores = predict(scene)
        seconds.append(time.perf_counter() - t0)
        evaluator.add(masks, scores, scene.instance, scene.semantic)
        if pictures is not None and len(seconds) <= n_pictures:
            pred = masks_to_instance(masks, scores)
            render_comparison(scene.points, [("input", np.zeros(scene.num_points, np.int64)),
                                             ("ground truth", scene.instance), ("prediction", pred)],
                              scene_file(pictures, scene.scene_id, ".png"), title=scene.scene_id)
            write_view(scene.points, [("ground truth", scene.instance), ("prediction", pred, scores)],
                       scene_file(pictures, scene.scene_id, ".html"), title=scene.scene_id)
    result = evaluator.compute()
    result.update(split=split, scenes=len(scenes), mode="class-agnostic" if data_cfg.segmentation.eval_class_ids is None
                  else f"classes {list(data_cfg.segmentation.eval_class_ids)}",
                  seconds_per_scene_median=float(np.median(seconds)) if seconds else float("nan"))
    return result


def write_seg_eval(result: dict, out_stem: Path, method: str) -> tuple[Path, Path]:
    """Write `<out_stem>.json` (all numbers), `<out_stem>.md` (the table) and `<out_stem>.csv` (the table's
    row: method, METRIC_COLUMNS x100 to 6 digits, scenes, num_gt, num_pred); returns the json and md paths."""
    out_stem = Path(out_stem)
    out_stem.parent.mkdir(parents=True, exist_ok=True)
    payload = {"method": method, **{k: v for k, v in result.items() if k != "per_threshold"},
               "per_threshold": {str(k): v for k, v in result.get("per_threshold", {}).items()}}
    json_path, md_path = out_stem.with_suffix(".json"), out_stem.with_suffix(".md")
    write_json(json_path, payload)
    unpredicted = result.get("gt_without_predictions") or 0
    note = f" ({unpredicted} without predictions, counted as no detections)" if unpredicted else ""
    write_text(md_path, f"{result['split']} split, {result['scenes']} scenes{note}, {result['mode']}\n\n"
                        + format_table({method: result}) + "\n")
    buf = io.StringIO()
    cell = lambda v: "" if v is None or not np.isfinite(v) else f"{100.0 * v:.6g}"  # noqa: E731
    csv.writer(buf, lineterminator="\n").writerows([
        ["method", *METRIC_COLUMNS, "scenes", "num_gt", "num_pred"],
        [method, *(cell(result.get(c)) for c in METRIC_COLUMNS), *(result.get(k, "") for k in ("scenes", "num_gt", "num_pred"))]])
    write_text(out_stem.with_suffix(".csv"), buf.getvalue())
    return json_path, md_path
