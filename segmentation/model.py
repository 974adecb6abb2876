"""The segmentation network: shared sparse U-Net backbone -> Mask3D head (wiring only)."""
from __future__ import annotations

from typing import Sequence

import torch
from torch import nn
from torch.profiler import record_function

from segmentation.backbone import SparseUNet
from segmentation.mask3d_head import Mask3DHead
from segmentation.postprocess import postprocess
from src.core.device import module_device
from src.core.errors import GrabsError


def resolved_seg_settings(seg_cfg, data_cfg) -> dict:
    """Values the seg config leaves to the dataset (null = `data.segmentation.*`)."""
    n_queries = seg_cfg.head.n_queries if seg_cfg.head.n_queries is not None else data_cfg.segmentation.n_queries
    min_points = (seg_cfg.inference.min_points if seg_cfg.inference.min_points is not None
                  else data_cfg.segmentation.min_points)
    return {"n_queries": int(n_queries), "min_points": int(min_points)}


class SegmentationModel(nn.Module):
    """points [B x (N_i, 3)] (colours [B x (N_i, 3)] in [0, 1] when `colour`) -> head output
    {"class_logits" (B, Q, 2), "mask_logits" [B x (Q, N_i)], "aux"}."""

    def __init__(self, backbone: SparseUNet, head: Mask3DHead, mask_threshold: float = 0.5, min_points: int = 0,
                 nms_iou: float | None = None, piece_gap: float | None = None, colour: bool = False):
        super().__init__()
        self.backbone, self.head, self.colour = backbone, head, bool(colour)
        self.mask_threshold, self.min_points = float(mask_threshold), int(min_points)
        self.nms_iou = None if nms_iou is None else float(nms_iou)
        self.piece_gap = None if piece_gap is None else float(piece_gap)

    def forward(self, points: Sequence[torch.Tensor], colours: Sequence[torch.Tensor | None] | None = None) -> dict:
        extra = None
        if self.colour:   # centred RGB after the geometric features (seg.backbone.colour)
            if colours is None or any(c is None for c in colours):
                raise GrabsError("this segmentation model reads colours (seg.backbone.colour) and a scene has none")
            extra = [c.to(p.device, p.dtype) - 0.5 for c, p in zip(colours, points)]
        feats = self.backbone(list(points), extra=extra)
        with record_function("seg.head"):
            return self.head(feats, list(points))

    @torch.inference_mode()
    def segment(self, points: torch.Tensor, colours: torch.Tensor | None = None) -> tuple[torch.Tensor, torch.Tensor]:
        """One scene (N, 3), its colours (N, 3) in [0, 1] or None -> (masks (K, N) bool, scores (K,)),
        best first (`postprocess`, with the model's inference options). Colours are read only by a
        model that was trained with them."""
        was_training = self.training
        self.eval()
        out = self([points], [colours])
        self.train(was_training)
        with record_function("seg.postprocess"):
            return postprocess(out["class_logits"][0], out["mask_logits"][0], self.mask_threshold, self.min_points,
                               self.nms_iou, points, self.piece_gap)

    def segment_scene(self, scene) -> tuple[torch.Tensor, torch.Tensor]:
        """`segment` of a `Scene` (its points, and its colours when it has them), on the model's device."""
        device = module_device(self)
        colours = None if scene.colors is None else torch.from_numpy(scene.colors).to(device)
        return self.segment(torch.from_numpy(scene.points).to(device), colours)
