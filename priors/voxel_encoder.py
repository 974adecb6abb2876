"""Our encoder option for f_G (`prior.encoder.shape_kind=voxel`): the occupancy grid of the canonical
points through a 3D CNN, pooled to a vector.

f_G always sees points already canonicalised by f_R and centred, so it needs no invariance that a
grid lacks. Measured here (docs/measurements/stage1.md), at initialisation the PointNet++ encoder
gives nearly the same vector for every shape, and fitting even one batch through it is several
times slower than with free per-shape codes; occupancy convolutions separate shapes from the
first steps. f_R keeps PointNet++.
"""
from __future__ import annotations

import math

import torch
from torch import nn


class VoxelEncoder(nn.Module):
    """Points (B, N, 3) (valid (B, N) bool or None) -> feature (B, out_dim).

    Occupancy on `resolution`^3 cells over [-extent, extent]^3 (points outside land in the border
    cells), then stride-2 convolutions down to 4^3 cells (`width`, 2 `width`, then 4 `width`
    channels) and a linear layer on the flattened 4^3 cells, which keeps where each part is."""

    def __init__(self, out_dim: int, resolution: int = 32, extent: float = 0.8, width: int = 16):
        super().__init__()
        levels = math.log2(resolution / 4)
        if resolution < 8 or levels != int(levels):
            raise ValueError(f"prior.encoder.voxel.resolution must be 4 * 2^k (>= 8), got {resolution}")
        self.resolution, self.extent, self.out_dim = int(resolution), float(extent), int(out_dim)
        widths = [1] + [int(width) * min(4, 2 ** i) for i in range(int(levels))]
        layers: list[nn.Module] = []
        for a, b in zip(widths[:-1], widths[1:]):
            layers += [nn.Conv3d(a, b, 3, 2, 1), nn.ReLU(inplace=True)]
        self.convs = nn.Sequential(*layers, nn.Flatten())
        self.head = nn.Linear(widths[-1] * 4 ** 3, self.out_dim)

    def occupancy(self, xyz: torch.Tensor, valid: torch.Tensor | None = None) -> torch.Tensor:
        """(B, N, 3) -> (B, 1, R, R, R) float, 1 where a valid point falls (axes x, y, z)."""
        b, n, _ = xyz.shape
        r = self.resolution
        cell = ((xyz / self.extent + 1) * 0.5 * r).floor().long().clamp(0, r - 1)
        flat = (cell[..., 0] * r + cell[..., 1]) * r + cell[..., 2]
        weight = xyz.new_ones(b, n) if valid is None else valid.to(xyz.dtype)
        counts = xyz.new_zeros(b, r ** 3).scatter_add_(1, flat, weight)
        return (counts > 0).to(xyz.dtype).view(b, 1, r, r, r)

    def _features(self, grid: torch.Tensor) -> torch.Tensor:
        return self.head(self.convs(grid))

    def forward(self, xyz: torch.Tensor, valid: torch.Tensor | None = None) -> torch.Tensor:
        grid = self.occupancy(xyz, valid)
        if self.training:
            return self._features(grid)
        # evaluation: one shape at a time, so a shape's code never depends on its batch-mates
        # (`priors/per_shape_linear.py`)
        return torch.cat([self._features(g) for g in grid.split(1)])
