"""ScanNet-benchmark instance-segmentation evaluation (AP / AP50 / AP25, plus GrabS's RC and PR).

Follows the protocol of ScanNet's `evaluate_semantic_instance.py` for one evaluated class:
strict IoU matching (IoU > threshold), greedy per-GT assignment, lower-scored duplicates as
false positives, unmatched predictions ignored when they lie mostly on void / ignored points,
and one PR curve pooled over all scenes. "Class agnostic" pools every object instance into one
class; "chair" mode (class_ids=[chair_id]) keeps only chair GT and makes every other point void.
"""
from __future__ import annotations

from typing import Sequence

import numpy as np

from src.core.errors import GrabsError

# Same construction as ScanNet (float artefacts included) so strictness at each threshold matches.
THRESHOLDS: tuple[float, ...] = tuple(float(t) for t in np.append(np.arange(0.5, 0.95, 0.05), 0.25))
METRIC_COLUMNS = ("AP", "AP50", "AP25", "RC", "RC50", "RC25", "PR", "PR50", "PR25")


class MetricsInputError(GrabsError, ValueError):
    """Malformed evaluator input (a ValueError, and a GrabsError so CLIs print one line)."""


def _check_inputs(pred_masks, pred_scores, gt_instance, gt_semantic):
    """Return (masks (K,N) bool, scores (K,) float64, gt_instance (N,), gt_semantic (N,)) or raise."""
    gt_instance, gt_semantic = np.asarray(gt_instance), np.asarray(gt_semantic)
    if gt_instance.ndim != 1:
        raise MetricsInputError(f"gt_instance must have shape (N,), got {gt_instance.shape}")
    n = gt_instance.shape[0]
    if gt_semantic.shape != (n,):
        raise MetricsInputError(f"gt_semantic must have shape ({n},) like gt_instance, got {gt_semantic.shape}")
    for name, arr in (("gt_instance", gt_instance), ("gt_semantic", gt_semantic)):
        if not np.issubdtype(arr.dtype, np.integer):
            raise MetricsInputError(f"{name} must be an integer array, got dtype {arr.dtype}")
    masks = np.asarray(pred_masks)
    if masks.size == 0 and masks.ndim < 2:  # "no predictions" given as an empty 1-D array
        masks = masks.reshape(0, n)
    if masks.ndim != 2 or masks.shape[1] != n:
        raise MetricsInputError(f"pred_masks must have shape (K, {n}) to match gt_instance, got {masks.shape}")
    if masks.dtype != bool:
        if not np.issubdtype(masks.dtype, np.integer) or not np.isin(masks, (0, 1)).all():
            # Refuse soft masks: binarising probabilities silently would change the results.
            raise MetricsInputError(f"pred_masks must be boolean (or 0/1 integers), got dtype {masks.dtype}")
        masks = masks.astype(bool)
    scores = np.asarray(pred_scores, dtype=np.float64)
    if scores.shape != (masks.shape[0],):
        raise MetricsInputError(f"pred_scores must have shape ({masks.shape[0]},) to match pred_masks, got {scores.shape}")
    if not np.isfinite(scores).all():
        raise MetricsInputError("pred_scores contains NaN or infinite values")
    return masks, scores, gt_instance, gt_semantic


def _average_precision(y_true: np.ndarray, y_score: np.ndarray, num_gt: int) -> float:
    """ScanNet's AP: PR points at each unique score (cumulated from the top), plus (R=0, P=1)."""
    if num_gt == 0:
        return float("nan")
    order = np.argsort(y_score, kind="stable")
    score_sorted, true_sorted = y_score[order], y_true[order]
    uniq_scores, first = np.unique(score_sorted, return_index=True)
    tp_before = np.concatenate(([0.0], np.cumsum(true_sorted)))[first]  # TPs scored below each threshold
    tp_at_or_above = true_sorted.sum() - tp_before
    n_at_or_above = len(score_sorted) - first
    precision = np.append(tp_at_or_above / np.maximum(n_at_or_above, 1), 1.0)
    recall = np.append(tp_at_or_above / num_gt, 0.0)
    # Step widths (r[i-1] - r[i+1]) / 2 with ScanNet's padding: r[0] in front, 0 at the end.
    padded = np.concatenate(([recall[0]], recall, [0.0]))
    widths = np.convolve(padded, [-0.5, 0.0, 0.5], "valid")
    return float(np.dot(precision, widths))


class InstanceEvaluator:
    """Accumulates scenes, then computes ScanNet AP and GrabS RC/PR for one evaluated class.

    class_ids: semantic ids of the evaluated class (None = class agnostic: every instance with
    gt_instance > 0 whose semantic is not in void_semantic_ids is an "object"). With class_ids
    given, instances of other semantics are void (e.g. chair mode: class_ids=[chair_id]).
    min_points: predictions and GT instances with fewer points are dropped / ignored.
    """

    def __init__(self, class_ids: Sequence[int] | None = None, min_points: int = 100, void_semantic_ids=()):
        self.class_ids = None if class_ids is None else np.asarray(list(class_ids), dtype=np.int64)
        self.void_semantic_ids = np.asarray(list(void_semantic_ids), dtype=np.int64)
        self.min_points = int(min_points)
        self.reset()

    def reset(self) -> None:
        """Forget all added scenes."""
        self._true = {t: [] for t in THRESHOLDS}  # per threshold: 1 = TP, 0 = FP, one per counted entry
        self._score = {t: [] for t in THRESHOLDS}
        self.num_gt = 0
        self.num_pred = 0

    def add(self, pred_masks, pred_scores, gt_instance, gt_semantic) -> None:
        """Add one scene: pred_masks (K, N) bool, pred_scores (K,), gt_instance (N,), gt_semantic (N,)."""
        masks, scores, gt_instance, gt_semantic = _check_inputs(pred_masks, pred_scores, gt_instance, gt_semantic)
        keep = masks.sum(axis=1) >= self.min_points
        masks, scores = masks[keep], scores[keep]
        self.num_pred += len(scores)

        # Compact GT labels: 0 = void point, 1..M = every labelled instance (of any class).
        labelled = gt_instance > 0
        inst_ids, inv = np.unique(gt_instance[labelled], return_inverse=True)
        label = np.zeros(len(gt_instance), dtype=np.int64)
        label[labelled] = inv + 1
        m = len(inst_ids)
        gt_size = np.bincount(label, minlength=m + 1)[1:]
        # An instance's class is the majority semantic of its points (robust to stray point labels).
        pairs, counts = np.unique(np.stack([label[labelled], gt_semantic[labelled]], 1), axis=0, return_counts=True)
        top = np.lexsort((-counts, pairs[:, 0]))  # per instance, most frequent semantic first
        first = np.r_[True, pairs[top, 0][1:] != pairs[top, 0][:-1]][: len(top)]
        inst_sem = pairs[top, 1][first].astype(np.int64)  # ordered by instance label 1..M
        is_class = ~np.isin(inst_sem, self.void_semantic_ids)
        if self.class_ids is not None:
            is_class &= np.isin(inst_sem, self.class_ids)
        counted = is_class & (gt_size >= self.min_points)
        self.num_gt += int(counted.sum())

        # inter[k, 0] = pred k's points on void; inter[k, j] = overlap with instance j (one pass, sparse).
        rows, cols = np.nonzero(masks)
        k = len(scores)
        inter = np.bincount(rows * (m + 1) + label[cols], minlength=k * (m + 1)).reshape(k, m + 1)
        pred_size = masks.sum(axis=1)
        iou = inter[:, 1:] / np.maximum(pred_size[:, None] + gt_size[None, :] - inter[:, 1:], 1)
        # Points that never make a prediction a FP: void, other-class instances, too-small GT.
        ignored = inter[:, 0] + (inter[:, 1:] * ~counted[None, :]).sum(axis=1)
        ignore_frac = ignored / np.maximum(pred_size, 1)

        for thr in THRESHOLDS:
            self._match_scene(thr, scores, inter, iou, counted, is_class, ignore_frac)

    def _match_scene(self, thr, scores, inter, iou, counted, is_class, ignore_frac) -> None:
        """ScanNet's greedy matching at one IoU threshold for one scene."""
        visited = np.zeros(len(scores), dtype=bool)
        true, score = self._true[thr], self._score[thr]
        for j in np.flatnonzero(counted):
            best = None  # score of this GT's TP so far
            for p in np.flatnonzero(inter[:, j + 1] > 0):  # prediction order, as in ScanNet
                if visited[p] or not iou[p, j] > thr:
                    continue
                if best is None:
                    best, visited[p] = scores[p], True
                else:  # duplicate: the lower of the two scores becomes a FP, the higher stays TP
                    true.append(0.0)
                    score.append(min(best, scores[p]))
                    best = max(best, scores[p])
            if best is not None:
                true.append(1.0)
                score.append(best)
        # Predictions overlapping no same-class GT (counted or small) above thr: FP unless mostly ignored.
        matches_any = (iou[:, is_class] > thr).any(axis=1)
        fp = ~matches_any & (ignore_frac <= thr)
        true.extend([0.0] * int(fp.sum()))
        score.extend(scores[fp].tolist())

    def compute(self) -> dict:
        """Metrics over all added scenes (pooled, not averaged per scene).

        Returns AP/AP50/AP25, RC/RC50/RC25, PR/PR50/PR25 (floats in [0, 1]; NaN without GT),
        "per_threshold": {thr: {"ap", "rc", "pr"}}, "num_gt" and "num_pred".
        """
        per = {}
        for thr in THRESHOLDS:
            y_true, y_score = np.asarray(self._true[thr]), np.asarray(self._score[thr])
            tp, n = float(y_true.sum()), len(y_true)
            nan = float("nan")
            rc = tp / self.num_gt if self.num_gt else nan
            # With GT but nothing counted as a prediction, precision is taken as 0 (like AP = 0).
            pr = nan if not self.num_gt else (tp / n if n else 0.0)
            per[round(thr, 2)] = {"ap": _average_precision(y_true, y_score, self.num_gt), "rc": rc, "pr": pr}
        out = {"per_threshold": per, "num_gt": self.num_gt, "num_pred": self.num_pred}
        main = [round(t, 2) for t in THRESHOLDS if not np.isclose(t, 0.25)]
        for key, name in (("ap", "AP"), ("rc", "RC"), ("pr", "PR")):
            vals = [per[t][key] for t in main]
            out[name] = float("nan") if np.isnan(vals).any() else float(np.mean(vals))
            out[name + "50"] = per[0.5][key]
            out[name + "25"] = per[0.25][key]
        return out


def format_table(results: dict[str, dict], columns=METRIC_COLUMNS) -> str:
    """Markdown table, one row per method; values x100 with one decimal, "-" for NaN / missing."""
    def cell(v):
        return "-" if v is None or not np.isfinite(v) else f"{100.0 * v:.1f}"

    lines = ["| Method | " + " | ".join(columns) + " |", "|---" * (len(columns) + 1) + "|"]
    for method, res in results.items():
        lines.append(f"| {method} | " + " | ".join(cell(res.get(c)) for c in columns) + " |")
    return "\n".join(lines)
