"""One-to-one matching of predicted queries to target masks (Hungarian, on a 2/5/2 cost)."""
from __future__ import annotations

import torch
import torch.nn.functional as F
from scipy.optimize import linear_sum_assignment

from src.core.device import to_numpy
from src.core.errors import GrabsError

OBJECT = 0  # class index of "object" in class logits (Q, 2); index 1 is "no-object"


def pairwise_bce(mask_logits: torch.Tensor, targets: torch.Tensor) -> torch.Tensor:
    """Mean binary cross-entropy over points for every (query, target) pair.

    mask_logits (Q, N) float, targets (T, N) float in {0, 1} -> (Q, T).
    BCE(x, t) = softplus(x) - t*x, so the pairwise sum is one matmul.
    """
    n = max(mask_logits.shape[1], 1)
    return (F.softplus(mask_logits).sum(1, keepdim=True) - mask_logits @ targets.T) / n


def pairwise_dice(mask_logits: torch.Tensor, targets: torch.Tensor) -> torch.Tensor:
    """Dice loss 1 - (2|p.t| + 1) / (|p| + |t| + 1) with p = sigmoid(logits), for every pair.

    mask_logits (Q, N), targets (T, N) float -> (Q, T). The +1 keeps empty masks finite.
    """
    p = mask_logits.sigmoid()
    inter = p @ targets.T
    return 1 - (2 * inter + 1) / (p.sum(1, keepdim=True) + targets.sum(1)[None] + 1)


def match_cost(class_logits: torch.Tensor, mask_logits: torch.Tensor, target_masks: torch.Tensor,
               class_w: float = 2.0, bce_w: float = 5.0, dice_w: float = 2.0) -> torch.Tensor:
    """Matching cost (Q, T): class_w * (-p_object) + bce_w * mean BCE + dice_w * dice loss.

    class_logits (Q, 2), mask_logits (Q, N), target_masks (T, N) bool.
    """
    if class_logits.ndim != 2 or class_logits.shape[1] != 2 or mask_logits.shape[0] != class_logits.shape[0]:
        raise GrabsError(f"class logits {tuple(class_logits.shape)} and mask logits {tuple(mask_logits.shape)} "
                         "must be (Q, 2) and (Q, N)")
    if target_masks.ndim != 2 or target_masks.shape[1] != mask_logits.shape[1]:
        raise GrabsError(f"target masks {tuple(target_masks.shape)} must be (T, {mask_logits.shape[1]})")
    logits, tgt = mask_logits.float(), target_masks.float()
    p_obj = class_logits.float().softmax(-1)[:, OBJECT]
    return (-class_w * p_obj[:, None] + bce_w * pairwise_bce(logits, tgt) + dice_w * pairwise_dice(logits, tgt))


@torch.no_grad()
def hungarian_match(class_logits: torch.Tensor, mask_logits: torch.Tensor, target_masks: torch.Tensor,
                    class_w: float = 2.0, bce_w: float = 5.0, dice_w: float = 2.0,
                    num_points: int | None = None,
                    generator: torch.Generator | None = None) -> tuple[torch.Tensor, torch.Tensor]:
    """Minimum-cost one-to-one assignment of queries to targets.

    class_logits (Q, 2), mask_logits (Q, N), target_masks (T, N) bool ->
    (pred_idx (K,) long, tgt_idx (K,) long), K = min(Q, T), sorted by pred_idx. With T = 0 both are
    empty; with T > Q only Q targets are matched (the rest go unsupervised this step).
    num_points: compute the mask costs on this many randomly chosen points (Mask3D's point
    sampling, shared by all pairs); None = all points.
    """
    dev = mask_logits.device
    if target_masks.shape[0] == 0 or mask_logits.shape[0] == 0:
        empty = torch.empty(0, dtype=torch.long, device=dev)
        return empty, empty.clone()
    if num_points is not None and num_points < mask_logits.shape[1]:
        # a CPU draw (generator or the global CPU one), then moved: the same points on every device
        pick = torch.randperm(mask_logits.shape[1], generator=generator)[:num_points].to(dev)
        mask_logits, target_masks = mask_logits[:, pick], target_masks[:, pick]
    cost = match_cost(class_logits, mask_logits, target_masks, class_w, bce_w, dice_w)
    if not torch.isfinite(cost).all():
        raise GrabsError("matching cost is not finite (NaN/inf in the predictions)")
    rows, cols = linear_sum_assignment(to_numpy(cost.double()))
    return (torch.as_tensor(rows, dtype=torch.long, device=dev),
            torch.as_tensor(cols, dtype=torch.long, device=dev))
