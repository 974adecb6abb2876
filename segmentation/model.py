"""The segmentation network: shared sparse U-Net backbone -> Mask3D head (wiring only)."""
from __future__ import annotations

from typing import Sequence

import torch
from torch import nn

from segmentation.backbone import SparseUNet
from segmentation.mask3d_head import Mask3DHead
from segmentation.postprocess import postprocess


def resolved_seg_settings(seg_cfg, data_cfg) -> dict:
    """Values the seg config leaves to the dataset (null = `data.segmentation.*`)."""
    n_queries = seg_cfg.head.n_queries if seg_cfg.head.n_queries is not None else data_cfg.segmentation.n_queries
    min_points = (seg_cfg.inference.min_points if seg_cfg.inference.min_points is not None
                  else data_cfg.segmentation.min_points)
    return {"n_queries": int(n_queries), "min_points": int(min_points)}


class SegmentationModel(nn.Module):
    """points [B x (N_i, 3)] -> head output {"class_logits" (B, Q, 2), "mask_logits" [B x (Q, N_i)], "aux"}."""

    def __init__(self, backbone: SparseUNet, head: Mask3DHead, mask_threshold: float = 0.5, min_points: int = 0,
                 nms_iou: float | None = None, piece_gap: float | None = None):
        super().__init__()
        self.backbone, self.head = backbone, head
        self.mask_threshold, self.min_points = float(mask_threshold), int(min_points)
        self.nms_iou = None if nms_iou is None else float(nms_iou)
        self.piece_gap = None if piece_gap is None else float(piece_gap)

    def forward(self, points: Sequence[torch.Tensor]) -> dict:
        return self.head(self.backbone(list(points)), list(points))

    @torch.inference_mode()
    def segment(self, points: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """One scene (N, 3) -> (masks (K, N) bool, scores (K,)), best first (`postprocess`, with the
        model's inference options)."""
        was_training = self.training
        self.eval()
        out = self([points])
        self.train(was_training)
        return postprocess(out["class_logits"][0], out["mask_logits"][0], self.mask_threshold, self.min_points,
                           self.nms_iou, points, self.piece_gap)
