"""Inference post-processing of one scene's decoder output into scored instance masks (the paper's,
with no NMS; `nms_iou` and `piece_gap` are our options)."""
from __future__ import annotations

import numpy as np
import torch

from src.core.errors import GrabsError
from src.geometry.pieces import mask_pieces

OBJECT = 0  # class index of "object"; index 1 is "no-object"
# a piece under this share of its mask is stray points at the mask's edge, not an object: dropped.
# At the quick threshold of 0.1 they were 107 of 219 masks in 10 quick test rooms (under 10 points
# each); without them the quick GrabS branch's test metrics are unchanged (AP 62.5, AP50 92.2)
MIN_PIECE_SHARE = 0.05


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
    object probability (Mask3D's score). With `piece_gap` (our option; None = the paper) and the
    scene's `points` (N, 3), each kept mask splits into its connected pieces (`src/geometry/pieces.py`,
    gaps of `piece_gap` median spacings), and every piece of at least `min_points` points (and one)
    and `MIN_PIECE_SHARE` of its mask is a mask of its own, scored on its own points: a query that covers two objects standing apart
    gives one mask per object. With `nms_iou` (our option; None = the paper), a mask whose IoU with
    a better-scoring kept mask exceeds it is dropped (greedy mask NMS).
    """
    if class_logits.ndim != 2 or class_logits.shape[1] != 2 or mask_logits.ndim != 2 \
            or mask_logits.shape[0] != class_logits.shape[0]:
        raise GrabsError(f"class logits {tuple(class_logits.shape)} and mask logits {tuple(mask_logits.shape)} "
                         "must be (Q, 2) and (Q, N)")
    probs = mask_logits.float().sigmoid()
    masks = probs > mask_threshold
    cls = class_logits.float().softmax(-1)
    keep = (cls.argmax(-1) == OBJECT) & (masks.sum(1) >= max(int(min_points), 1))
    masks, probs, objectness = masks[keep], probs[keep], cls[keep, OBJECT]
    if piece_gap is not None:
        if points is None or points.shape != (mask_logits.shape[1], 3):
            raise GrabsError(f"the piece filter needs the scene's points (N, 3) with N = {mask_logits.shape[1]}")
        masks, owner = _split_pieces(masks, points, float(piece_gap), int(min_points))
        probs, objectness = probs[owner], objectness[owner]
    scores = (probs * masks).sum(1) / masks.sum(1).clamp_min(1) * objectness
    order = scores.argsort(descending=True, stable=True)
    masks, scores = masks[order], scores[order]
    if nms_iou is not None and len(scores) > 1:
        masks, scores = mask_nms(masks, scores, float(nms_iou))
    return masks, scores


def _split_pieces(masks: torch.Tensor, points: torch.Tensor, gap: float,
                  min_points: int) -> tuple[torch.Tensor, torch.Tensor]:
    """masks (K, N) bool -> their pieces (P, N) bool and the mask each came from (P,) long."""
    xyz = points.detach().cpu().numpy()
    found: dict[bytes, torch.Tensor] = {}      # equal masks (a poor model's often are) split once
    pieces = []
    for m in masks.cpu().numpy():
        key = np.packbits(m).tobytes()
        if key not in found:
            found[key] = torch.from_numpy(mask_pieces(xyz, m, gap, min_points, MIN_PIECE_SHARE))
        pieces.append(found[key])
    owner = torch.cat([torch.full((len(p),), k, dtype=torch.long) for k, p in enumerate(pieces)]) if pieces \
        else torch.zeros(0, dtype=torch.long)
    split = torch.cat(pieces) if pieces else masks.new_zeros((0, masks.shape[1]))
    return split.to(masks.device), owner.to(masks.device)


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
