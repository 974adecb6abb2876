"""Inference post-processing of one scene's decoder output into scored instance masks (the paper's,
with no NMS; `nms_iou` and `piece_gap` are our options)."""
from __future__ import annotations

import torch

from src.core.errors import GrabsError
from src.core.pieces import largest_piece

OBJECT = 0  # class index of "object"; index 1 is "no-object"


@torch.no_grad()
def postprocess(class_logits: torch.Tensor, mask_logits: torch.Tensor, mask_threshold: float = 0.5,
                min_points: int = 100, nms_iou: float | None = None, points: torch.Tensor | None = None,
                piece_gap: float | None = None) -> tuple[torch.Tensor, torch.Tensor]:
    """Instance masks and confidences of one scene.

    class_logits (Q, 2), mask_logits (Q, N) -> masks (K, N) bool, scores (K,) float, sorted by
    descending score (ties keep query order). A query is kept when its argmax class is "object"
    (a tie counts as object) and its mask {sigmoid > mask_threshold} has at least `min_points`
    points and at least one. ">=" (not "> 100") so that exactly the masks the evaluator
    keeps (it drops masks with < 100 points) survive. score = mean sigmoid inside the mask x
    object probability (Mask3D's score). With `nms_iou` (our option; None = the paper), a mask whose
    IoU with a better-scoring kept mask exceeds it is dropped (greedy mask NMS). With `piece_gap`
    (our option; None = the paper) and the scene's `points` (N, 3), each object query's mask first
    shrinks to its largest connected piece (`src/core/pieces.py`, gaps of `piece_gap` median spacings):
    a mask that bleeds into a neighbour standing apart loses the neighbour's points.
    """
    if class_logits.ndim != 2 or class_logits.shape[1] != 2 or mask_logits.ndim != 2 \
            or mask_logits.shape[0] != class_logits.shape[0]:
        raise GrabsError(f"class logits {tuple(class_logits.shape)} and mask logits {tuple(mask_logits.shape)} "
                         "must be (Q, 2) and (Q, N)")
    probs = mask_logits.float().sigmoid()
    masks = probs > mask_threshold
    cls = class_logits.float().softmax(-1)
    if piece_gap is not None:
        if points is None or points.shape != (mask_logits.shape[1], 3):
            raise GrabsError(f"the piece filter needs the scene's points (N, 3) with N = {mask_logits.shape[1]}")
        masks = _largest_pieces(masks, cls.argmax(-1) == OBJECT, points, float(piece_gap), int(min_points))
    counts = masks.sum(1)
    keep = (cls.argmax(-1) == OBJECT) & (counts >= max(int(min_points), 1))
    mean_inside = (probs * masks).sum(1) / counts.clamp_min(1)
    scores = (mean_inside * cls[:, OBJECT])[keep]
    order = scores.argsort(descending=True, stable=True)
    masks, scores = masks[keep][order], scores[order]
    if nms_iou is not None and len(scores) > 1:
        masks, scores = mask_nms(masks, scores, float(nms_iou))
    return masks, scores


def _largest_pieces(masks: torch.Tensor, is_object: torch.Tensor, points: torch.Tensor, gap: float,
                    min_points: int) -> torch.Tensor:
    """masks (Q, N) bool -> each object query's mask with at least `min_points` points reduced to its
    largest piece (the others would be dropped anyway; a piece only shrinks a mask)."""
    xyz = points.detach().cpu().numpy()
    out = masks.clone()
    for q in torch.nonzero(is_object & (masks.sum(1) >= max(min_points, 1))).flatten().tolist():
        out[q] = torch.from_numpy(largest_piece(xyz, masks[q].cpu().numpy(), gap)).to(masks.device)
    return out


def mask_nms(masks: torch.Tensor, scores: torch.Tensor, iou: float) -> tuple[torch.Tensor, torch.Tensor]:
    """Greedy NMS on point masks (K, N) bool sorted best first: keeps a mask unless its IoU with a
    kept one exceeds `iou`. By hand: torchvision's NMS takes boxes, not point masks; K is the few
    queries of one scene, so the (K, K) IoU matrix is small."""
    m = masks.float()
    inter = m @ m.T
    sizes = m.sum(1)
    ious = inter / (sizes[:, None] + sizes[None, :] - inter).clamp_min(1.0)
    kept = torch.zeros(len(scores), dtype=torch.bool)
    for k in range(len(scores)):
        kept[k] = not bool((ious[k, kept] > iou).any())
    return masks[kept], scores[kept]
