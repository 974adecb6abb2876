"""The shared backbone f_bone: a residual sparse voxel U-Net giving per-point features.

points (N, 3) → voxels (5 cm) → stem → [residual blocks → stride-2 conv] per level → deepest
blocks → [transposed conv → concat skip → residual blocks] per level → linear → per point.

Normalisation is LayerNorm over each voxel's channels by default. BatchNorm1d over voxels has
enough samples even for one scene, but its batch statistics make a scene's features depend on
the other scenes in the batch and differ between train() and eval(); the discovery branch runs
rollouts and PPO updates through this backbone, and that mismatch is exactly what made the
authors' PPO ratio ≠ 1 before the first step (STYLE.md). LayerNorm has no running statistics,
so rollout and update see the same features for any batch size (1–8 scenes). `norm="batch"`
stays available for comparison.
"""
from __future__ import annotations

from dataclasses import dataclass

import torch
from torch import nn
from torch.profiler import record_function

from segmentation.sparse_conv import SparseConv3d, SparseConvTranspose3d, SubmanifoldConv3d
from segmentation.sparse_tensor import SparseTensor
from segmentation.scene_frame import scene_relative_features
from segmentation.voxelize import (batch_index_from_offset, check_points, collate, devoxelize, split_by_offset, voxel_mean,
                                   voxelize)
from src.core.errors import GrabsError

NORMS = ("layer", "batch")


def make_norm(kind: str, channels: int) -> nn.Module:
    """Per-voxel normalisation over (M, C) features."""
    if kind == "layer":
        return nn.LayerNorm(channels)
    if kind == "batch":
        return nn.BatchNorm1d(channels)
    raise GrabsError(f"unknown norm '{kind}', expected one of {NORMS}")


class NormReLU(nn.Module):
    """norm then ReLU on a SparseTensor's features."""

    def __init__(self, norm: str, channels: int) -> None:
        super().__init__()
        self.norm = make_norm(norm, channels)

    def forward(self, x: SparseTensor) -> SparseTensor:
        return x.with_feats(torch.relu(self.norm(x.feats)))


class ResidualBlock(nn.Module):
    """relu(norm(conv(relu(norm(conv(x))))) + shortcut(x)), two submanifold 3x3x3 convs."""

    def __init__(self, c_in: int, c_out: int, norm: str) -> None:
        super().__init__()
        self.conv1 = SubmanifoldConv3d(c_in, c_out, 3)
        self.act1 = NormReLU(norm, c_out)
        self.conv2 = SubmanifoldConv3d(c_out, c_out, 3)
        self.norm2 = make_norm(norm, c_out)
        # A 1x1 projection where the width changes (the decoder's concatenated skip).
        self.shortcut = None if c_in == c_out else nn.Sequential(nn.Linear(c_in, c_out, bias=False),
                                                                 make_norm(norm, c_out))

    def forward(self, x: SparseTensor) -> SparseTensor:
        h = self.norm2(self.conv2(self.act1(self.conv1(x))).feats)
        skip = x.feats if self.shortcut is None else self.shortcut(x.feats)
        return x.with_feats(torch.relu(h + skip))


def _blocks(c_in: int, c_out: int, n: int, norm: str) -> nn.Sequential:
    return nn.Sequential(*[ResidualBlock(c_in if i == 0 else c_out, c_out, norm) for i in range(n)])


@dataclass
class BackboneOutput:
    """Everything a head may need from one batched forward.

    point_feats: (N, out_dim) per point, scenes concatenated as in `offset` (B,).
    voxels: SparseTensor (M0, out_dim) at stride 1; point_to_voxel (N,) its row per point.
    levels: decoder SparseTensors coarse → fine, widths[::-1] channels (the first is the
        deepest encoder output); point_to_level[l] (N,) the row of each point in levels[l].
    """
    point_feats: torch.Tensor
    offset: torch.Tensor
    voxels: SparseTensor
    point_to_voxel: torch.Tensor
    levels: list[SparseTensor]
    point_to_level: list[torch.Tensor]


class SparseUNet(nn.Module):
    """Residual sparse U-Net over 3D points; see the module docstring for the layout.

    in_dim: input feature width per point (4 for `scene_relative_features`).
    widths: channels per level, level l at stride 2^l (e.g. [32, 64, 128, 256, 256]).
    out_dim: per-point output width. blocks_per_level: residual blocks per level and side.
    voxel_size: metres per voxel at level 0. norm: "layer" (default) or "batch".
    """

    def __init__(self, in_dim: int, widths: list[int], out_dim: int, blocks_per_level: int = 1,
                 voxel_size: float = 0.05, norm: str = "layer") -> None:
        super().__init__()
        widths = [int(w) for w in widths]
        if len(widths) < 1 or min(widths) < 1:
            raise GrabsError(f"backbone widths must be a non-empty list of positive ints, got {widths}")
        if blocks_per_level < 1:
            raise GrabsError(f"blocks_per_level must be >= 1, got {blocks_per_level}")
        if not voxel_size > 0:
            raise GrabsError(f"voxel_size must be > 0, got {voxel_size}")
        make_norm(norm, 1)  # validates the name
        self.in_dim, self.widths, self.out_dim = in_dim, widths, out_dim
        self.voxel_size = float(voxel_size)
        n = blocks_per_level
        self.stem = SubmanifoldConv3d(in_dim, widths[0], 3)
        self.stem_act = NormReLU(norm, widths[0])
        self.encoder = nn.ModuleList([_blocks(w, w, n, norm) for w in widths])
        self.down = nn.ModuleList([SparseConv3d(a, b) for a, b in zip(widths[:-1], widths[1:])])
        self.down_act = nn.ModuleList([NormReLU(norm, b) for b in widths[1:]])
        self.up = nn.ModuleList([SparseConvTranspose3d(b, a) for a, b in zip(widths[:-1], widths[1:])])
        self.up_act = nn.ModuleList([NormReLU(norm, a) for a in widths[:-1]])
        self.decoder = nn.ModuleList([_blocks(2 * w, w, n, norm) for w in widths[:-1]])
        self.head = nn.Linear(widths[0], out_dim)

    def forward(self, points: list[torch.Tensor], feats: list[torch.Tensor] | None = None,
                extra: list[torch.Tensor] | None = None) -> list[torch.Tensor]:
        """B clouds (N_b, 3) [features (N_b, in_dim)] [extra features (N_b, E)] -> B per-point features (N_b, out_dim)."""
        xyz, f, offset = collate(points, feats)
        e = None if extra is None else torch.cat(list(extra))
        return split_by_offset(self.forward_batched(xyz, offset, f, e).point_feats, offset)

    def forward_batched(self, points: torch.Tensor, offset: torch.Tensor,
                        feats: torch.Tensor | None = None, extra: torch.Tensor | None = None) -> BackboneOutput:
        """Concatenated clouds (N, 3), offset (B,) cumulative counts, features (N, in_dim).

        Features default to `scene_relative_features` (4), followed by the `extra` per-point features
        (N, E) when given (colours: in_dim must then be 4 + E).
        """
        check_points(points)
        batch = batch_index_from_offset(offset)
        if batch.shape[0] != points.shape[0]:
            raise GrabsError(f"offset ends at {int(offset[-1])} but there are {points.shape[0]} points")
        with record_function("seg.voxelize"):     # labels of the time breakdown (benchmarks/bench_seg.py)
            if feats is None:
                feats = scene_relative_features(points, batch, len(offset))
                if extra is not None:
                    feats = torch.cat([feats, extra.to(feats.dtype)], dim=1)
            if feats.shape != (points.shape[0], self.in_dim):
                raise GrabsError(f"backbone expects point features ({points.shape[0]}, {self.in_dim}), "
                                 f"got {tuple(feats.shape)}")
            coords, p2v = voxelize(points, self.voxel_size, batch)
            x = SparseTensor(coords, voxel_mean(feats.to(self.head.weight.dtype), p2v, len(coords)))

        with record_function("seg.level0.down"):
            x = self.stem_act(self.stem(x))
        skips = []
        for level, blocks in enumerate(self.encoder):
            with record_function(f"seg.level{level}.down"):
                x = blocks(x)
            if level < len(self.down):
                skips.append(x)
                with record_function(f"seg.level{level + 1}.down"):
                    x = self.down_act[level](self.down[level](x))
        levels = [x]
        for level in range(len(self.up) - 1, -1, -1):
            skip = skips[level]
            with record_function(f"seg.level{level}.up"):
                up = self.up_act[level](self.up[level](x, skip))
                x = self.decoder[level](skip.with_feats(torch.cat([up.feats, skip.feats], dim=1)))
            levels.append(x)
        with record_function("seg.level0.up"):
            voxels = x.with_feats(self.head(x.feats))

        # Row of every point at each level, composing the cached child -> parent maps.
        point_to_level = [p2v]
        for skip in skips:
            point_to_level.append(skip.parents(2)[point_to_level[-1]])
        return BackboneOutput(devoxelize(voxels.feats, p2v), offset, voxels, p2v, levels, point_to_level[::-1])


def with_colour_inputs(state: dict, in_dim: int) -> dict:
    """A geometry-only network's state dict, its stem widened to `in_dim` inputs with zero weights on
    the new (colour) ones: the widened network computes what the original did until training moves them."""
    weight = state.get("backbone.stem.weight")
    if weight is None or weight.shape[1] >= in_dim:
        return state
    pad = weight.new_zeros(weight.shape[0], in_dim - weight.shape[1], weight.shape[2])
    return {**state, "backbone.stem.weight": torch.cat([weight, pad], dim=1)}
