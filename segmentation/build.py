"""Build the segmentation networks and loss from the `seg` config section."""
from __future__ import annotations

from typing import Any, Mapping

from omegaconf import OmegaConf

from segmentation.backbone import SparseUNet
from segmentation.mask3d_head import Mask3DHead
from segmentation.model import SegmentationModel, resolved_seg_settings
from src.core.errors import GrabsError


def build_backbone(cfg: Mapping[str, Any], in_dim: int = 4) -> SparseUNet:
    """From the `seg.backbone` group: voxel_size, widths, out_dim, optional blocks_per_level and norm.
    The sparse convolutions are our own torch implementation (segmentation/sparse_conv.py), the same
    code on a CPU and on a GPU."""
    for key in ("voxel_size", "widths", "out_dim"):
        if key not in cfg:
            raise GrabsError(f"seg.backbone.{key} is missing")
    return SparseUNet(in_dim, list(cfg["widths"]), int(cfg["out_dim"]), blocks_per_level=int(cfg.get("blocks_per_level", 1)),
                      voxel_size=float(cfg["voxel_size"]), norm=str(cfg.get("norm", "layer")))


def build_head(head_cfg, feat_dim: int) -> Mask3DHead:
    """From `seg.head` (with `n_queries` resolved) over backbone features of `feat_dim`."""
    h = head_cfg
    return Mask3DHead(feat_dim, hidden_dim=int(h.hidden_dim), n_queries=int(h.n_queries), n_heads=int(h.n_heads),
                      ffn_dim=int(h.ffn_dim), n_layers=int(h.n_layers), query_init=str(h.query_init),
                      max_attention_points=h.max_attention_points, subset_sampling=str(h.subset_sampling),
                      masked_attention=bool(h.masked_attention), dropout=float(h.dropout),
                      mask_position=bool(h.mask_position))


def build_model(seg_cfg, data_cfg, backbone: SparseUNet | None = None) -> SegmentationModel:
    """`backbone`: an existing one to share (joint RL + segmentation training); default a new one."""
    settings = resolved_seg_settings(seg_cfg, data_cfg)
    colour = bool(seg_cfg.backbone.colour)
    if backbone is None:
        backbone = build_backbone(seg_cfg.backbone, in_dim=4 + 3 * colour)
    elif colour:
        raise GrabsError("seg.backbone.colour needs the segmentation network's own backbone (not the joint form's shared one)")
    head_cfg = OmegaConf.create({**OmegaConf.to_container(seg_cfg.head), "n_queries": settings["n_queries"]})
    # a seg config without `nms_iou` / `piece_gap` gets the paper's post-processing (neither)
    inference = seg_cfg.inference
    gap = inference.get("piece_gap")
    if gap is not None and not float(gap) > 1.0:
        raise GrabsError(f"seg.inference.piece_gap must be > 1 (median point spacings) or null, got {gap}")
    threshold = inference.mask_threshold
    if threshold is None or not 0.0 < float(threshold) < 1.0:
        raise GrabsError(f"seg.inference.mask_threshold must be a probability in (0, 1), got {threshold}")
    return SegmentationModel(backbone, build_head(head_cfg, backbone.out_dim), float(threshold),
                             settings["min_points"], inference.get("nms_iou"), gap, colour)


def build_criterion(loss_cfg):
    """The `SetCriterion` of `seg.loss` (imported here: inference needs neither it nor scipy's matcher)."""
    from segmentation.criterion import SetCriterion

    points = loss_cfg.match_points
    return SetCriterion(float(loss_cfg.class_weight), float(loss_cfg.bce_weight), float(loss_cfg.dice_weight),
                        float(loss_cfg.no_object_weight), None if points is None else int(points))
