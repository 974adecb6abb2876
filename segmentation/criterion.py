"""Set loss for the mask decoder: Hungarian matching per scene and stage, then CE + BCE + dice."""
from __future__ import annotations

from typing import Sequence

import torch
import torch.nn.functional as F
from torch import nn

from segmentation.matcher import hungarian_match
from src.core.distributed import SINGLE, Distributed
from src.core.errors import GrabsError

OBJECT, NO_OBJECT = 0, 1


def dice_loss(mask_logits: torch.Tensor, targets: torch.Tensor) -> torch.Tensor:
    """Per-pair dice loss: mask_logits (K, N), targets (K, N) float -> (K,)."""
    p = mask_logits.sigmoid()
    return 1 - (2 * (p * targets).sum(1) + 1) / (p.sum(1) + targets.sum(1) + 1)


def stage_losses(class_logits: torch.Tensor, mask_logits: Sequence[torch.Tensor],
                 targets: Sequence[torch.Tensor], no_object_weight: float, match_kwargs: dict,
                 ranks: Distributed = SINGLE, share: float = 1.0) -> dict:
    """Losses of one decoder stage.

    class_logits (B, Q, 2), mask_logits B x (Q, N_i), targets B x (T_i, N_i) bool ->
    {"loss_ce", "loss_bce", "loss_dice"} scalars. CE is the class-weighted mean over all B*Q
    queries (matched = object, others = no-object); BCE (mean over points) and dice are means over
    all matched pairs of the batch, and exactly 0 (still in the graph) when nothing is matched.
    Under data parallelism (`ranks`) the B scenes are this rank's share of the global batch: each
    mean is world x (this rank's sum) / (the global count), so the gradients DDP averages over
    ranks are those of the global batch's means. `share` 0 marks a rank without scenes in this
    batch (it runs a stand-in scene that counts nothing).
    """
    b, q, _ = class_logits.shape
    labels = torch.full((b, q), NO_OBJECT, dtype=torch.long, device=class_logits.device)
    pred_masks, tgt_masks = [], []
    for i, (logits, tgt) in enumerate(zip(mask_logits, targets)):
        pi, ti = hungarian_match(class_logits[i].detach(), logits.detach(), tgt, **match_kwargs)
        labels[i, pi] = OBJECT
        pred_masks.append(logits[pi])
        tgt_masks.append(tgt[ti].to(logits.dtype))
    weight = class_logits.new_ones(2)
    weight[NO_OBJECT] = no_object_weight
    ce_sum = F.cross_entropy(class_logits.reshape(b * q, 2), labels.reshape(-1), weight=weight, reduction="sum")
    ce_count = ranks.global_count(share * weight[labels].sum().detach())
    loss_ce = ranks.world * share * ce_sum / ce_count.clamp_min(1e-12)
    n_pairs = ranks.global_count(class_logits.new_tensor(share * sum(len(m) for m in pred_masks)))
    if float(n_pairs) == 0 or not any(len(p) for p in pred_masks):
        zero = sum(m.sum() for m in mask_logits) * 0.0  # keeps every output in the graph
        return {"loss_ce": loss_ce, "loss_bce": zero, "loss_dice": zero}
    # scenes differ in N_i, so the per-pair losses are computed per scene and pooled
    bce = torch.cat([F.binary_cross_entropy_with_logits(p, t, reduction="none").mean(1)
                     for p, t in zip(pred_masks, tgt_masks) if len(p)])
    dice = torch.cat([dice_loss(p, t) for p, t in zip(pred_masks, tgt_masks) if len(p)])
    scale = ranks.world * share / n_pairs
    return {"loss_ce": loss_ce, "loss_bce": scale * bce.sum(), "loss_dice": scale * dice.sum()}


class SetCriterion(nn.Module):
    """Mask3D set loss on the final and every auxiliary output of `Mask3DHead`.

    forward(outputs, targets): outputs is the head's dict, targets a list of B bool masks
    (T_i, N_i) (T_i may be 0). Returns `loss_ce`, `loss_bce`, `loss_dice` (final stage),
    `loss_ce_aux{k}` etc. for aux stage k, and `loss` = sum over all stages of
    class_weight*ce + bce_weight*bce + dice_weight*dice. The matcher uses the same weights.
    """

    def __init__(self, class_weight: float = 2.0, bce_weight: float = 5.0, dice_weight: float = 2.0,
                 no_object_weight: float = 0.1, match_points: int | None = None):
        super().__init__()
        self.class_weight, self.bce_weight, self.dice_weight = class_weight, bce_weight, dice_weight
        self.no_object_weight = no_object_weight
        self.match_kwargs = {"class_w": class_weight, "bce_w": bce_weight, "dice_w": dice_weight,
                             "num_points": match_points}

    def forward(self, outputs: dict, targets: Sequence[torch.Tensor], ranks: Distributed = SINGLE,
                share: float = 1.0) -> dict:
        """`ranks`, `share`: data-parallel training (see `stage_losses`); the defaults are one process."""
        masks = outputs["mask_logits"]
        if len(targets) != len(masks):
            raise GrabsError(f"got {len(targets)} target sets for {len(masks)} scenes")
        for i, (m, t) in enumerate(zip(masks, targets)):
            if t.ndim != 2 or t.shape[1] != m.shape[1]:
                raise GrabsError(f"scene {i}: target masks {tuple(t.shape)} must be (T, {m.shape[1]})")
        stages = [("", outputs)] + [(f"_aux{k}", aux) for k, aux in enumerate(outputs.get("aux", []))]
        losses, total = {}, 0.0
        for suffix, out in stages:
            part = stage_losses(out["class_logits"], out["mask_logits"], targets, self.no_object_weight,
                                self.match_kwargs, ranks, share)
            total = total + (self.class_weight * part["loss_ce"] + self.bce_weight * part["loss_bce"]
                             + self.dice_weight * part["loss_dice"])
            losses.update({k + suffix: v for k, v in part.items()})
        losses["loss"] = total
        return losses
