"""Points ↔ voxels: batching ragged clouds with an `offset`, voxel indices, feature pooling.

Batches follow Pointcept: the clouds of B scenes are concatenated into (N, 3) and
`offset` (B,) holds the cumulative point counts, so scene b is rows offset[b-1]:offset[b].
"""
from __future__ import annotations

import torch

from segmentation.sparse_tensor import check_key_range, delinearise, linearise
from src.core.errors import GrabsError


def check_points(points: torch.Tensor, name: str = "points") -> None:
    """Raise GrabsError unless points is a non-empty, finite (N, 3) float tensor."""
    if not isinstance(points, torch.Tensor):
        raise GrabsError(f"{name} must be a torch.Tensor, got {type(points).__name__}")
    if points.ndim != 2 or points.shape[1] != 3:
        raise GrabsError(f"{name} must have shape (N, 3), got {tuple(points.shape)}")
    if points.shape[0] == 0:
        raise GrabsError(f"{name} is empty")
    if not points.is_floating_point():
        raise GrabsError(f"{name} must be a float tensor, got {points.dtype}")
    if not torch.isfinite(points).all():
        raise GrabsError(f"{name} contains NaN or inf")


def collate(points: list[torch.Tensor], feats: list[torch.Tensor] | None = None
            ) -> tuple[torch.Tensor, torch.Tensor | None, torch.Tensor]:
    """Concatenate B clouds (N_b, 3) [and features (N_b, C)] -> (N, 3), (N, C) | None, offset (B,)."""
    if len(points) == 0:
        raise GrabsError("collate needs at least one point cloud")
    for b, p in enumerate(points):
        check_points(p, f"points[{b}]")
    if feats is not None:
        if len(feats) != len(points):
            raise GrabsError(f"collate got {len(points)} clouds but {len(feats)} feature tensors")
        for b, (p, f) in enumerate(zip(points, feats)):
            if f.ndim != 2 or f.shape[0] != p.shape[0]:
                raise GrabsError(f"feats[{b}] must be ({p.shape[0]}, C), got {tuple(f.shape)}")
    offset = torch.cumsum(torch.tensor([p.shape[0] for p in points], device=points[0].device), 0)
    return torch.cat(points), None if feats is None else torch.cat(feats), offset


def batch_index_from_offset(offset: torch.Tensor) -> torch.Tensor:
    """Scene index (N,) int64 of each point from offset (B,) cumulative counts."""
    counts = torch.diff(offset, prepend=offset.new_zeros(1))
    if (counts <= 0).any():
        raise GrabsError(f"offset must be strictly increasing and start above 0, got {offset.tolist()}")
    return torch.repeat_interleave(torch.arange(len(offset), device=offset.device), counts)


def split_by_offset(x: torch.Tensor, offset: torch.Tensor) -> list[torch.Tensor]:
    """Rows (N, ...) back into a list of B tensors (N_b, ...)."""
    counts = torch.diff(offset, prepend=offset.new_zeros(1))
    return list(torch.split(x, counts.tolist()))


def voxelize(points: torch.Tensor, voxel_size: float, batch_index: torch.Tensor | None = None
             ) -> tuple[torch.Tensor, torch.Tensor]:
    """Occupied voxels of points (N, 3).

    Returns coords (M, 4) int64 [batch, floor(x / v), floor(y / v), floor(z / v)], sorted by
    (batch, x, y, z), and point_to_voxel (N,) int64 with coords[point_to_voxel[i]] the voxel of
    point i. batch_index (N,) int64 defaults to all zeros.
    """
    check_points(points)
    if not voxel_size > 0:
        raise GrabsError(f"voxel_size must be > 0, got {voxel_size}")
    n = points.shape[0]
    if batch_index is None:
        batch_index = torch.zeros(n, dtype=torch.int64, device=points.device)
    elif batch_index.shape != (n,) or batch_index.dtype != torch.int64:
        raise GrabsError(f"batch_index must be ({n},) int64, got {tuple(batch_index.shape)} {batch_index.dtype}")
    grid = torch.floor(points / voxel_size).to(torch.int64)
    full = torch.cat([batch_index.unsqueeze(1), grid], dim=1)                    # (N, 4)
    lo = full.min(dim=0).values
    extent = full.max(dim=0).values - lo + 1
    check_key_range(extent)
    # Unique over 1-D keys is much faster than torch.unique(dim=0) on rows.
    uniq, point_to_voxel = torch.unique(linearise(full, lo, extent), sorted=True, return_inverse=True)
    return delinearise(uniq, lo, extent), point_to_voxel


def voxel_mean(point_feats: torch.Tensor, point_to_voxel: torch.Tensor, n_voxels: int) -> torch.Tensor:
    """Average point features (N, C) into voxels -> (n_voxels, C); empty voxels get zeros."""
    total = point_feats.new_zeros(n_voxels, point_feats.shape[1]).index_add_(0, point_to_voxel, point_feats)
    counts = torch.bincount(point_to_voxel, minlength=n_voxels).clamp_(min=1).to(point_feats.dtype)
    return total / counts.unsqueeze(1)


def devoxelize(voxel_feats: torch.Tensor, point_to_voxel: torch.Tensor) -> torch.Tensor:
    """Voxel features (M, C) back onto points -> (N, C): each point takes its voxel's row."""
    return voxel_feats.index_select(0, point_to_voxel)
