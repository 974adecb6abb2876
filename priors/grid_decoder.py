"""Our decoder option `prior.decoder.kind=grid`: z -> a 3D feature grid -> a small MLP per query.

The paper's decoder (`priors/sdf_decoder.py`) is one MLP over concat(z, xyz): every query pays for
the whole network, and a global code must describe the surface everywhere through the same weights.
Here z is first decoded once per shape, by transposed 3D convolutions, into a feature grid
(F channels on R^3 nodes over [-extent, extent]^3); each query then reads its trilinearly
interpolated feature and passes it, with a Fourier encoding of xyz, through a narrow residual MLP
(the local decoder of convolutional occupancy networks, fed from a global latent). All shape
information still flows through z, so the latent bottleneck, the KL and the latent checks are
those of the MLP decoder.
"""
from __future__ import annotations

import math

import torch
from torch import nn
from torch.nn import functional as F

from priors.per_shape_linear import linear_per_row
from priors.sdf_decoder import ResidualBlock, fourier_features

BASE_RESOLUTION = 4  # the first grid, from one linear layer on z; each transposed conv doubles it


class GridSDFDecoder(nn.Module):
    """(z (B, L), queries (B, Q, 3)) -> signed distance (B, Q).

    `resolution` (4 * 2^k) nodes per axis of the feature grid, `channels` features at each node,
    `extent`: the grid spans [-extent, extent]^3 of the centred canonical frame (queries outside
    read the border features). The query MLP has `width` units and `n_blocks` residual blocks.
    """

    def __init__(self, latent_dim: int, width: int = 64, n_blocks: int = 2, fourier_frequencies: int = 0,
                 latent_scale: float = 1.0, resolution: int = 16, channels: int = 16, extent: float = 0.8):
        super().__init__()
        levels = math.log2(resolution / BASE_RESOLUTION)
        if resolution < BASE_RESOLUTION or levels != int(levels):
            raise ValueError(f"prior.decoder.grid.resolution must be 4 * 2^k, got {resolution}")
        self.fourier_frequencies, self.latent_scale, self.extent = int(fourier_frequencies), float(latent_scale), float(extent)
        self.query_dim = 3 + 6 * self.fourier_frequencies
        # channels halve per doubling down to `channels` (at most 64): coarse levels carry the most features
        widths = [min(max(channels, 64), channels * 2 ** (int(levels) - i)) for i in range(int(levels) + 1)]
        self.base_channels = widths[0]
        self.to_grid = nn.Linear(latent_dim, widths[0] * BASE_RESOLUTION ** 3)
        self.upsample = nn.ModuleList(nn.ConvTranspose3d(a, b, kernel_size=4, stride=2, padding=1)
                                      for a, b in zip(widths[:-1], widths[1:]))
        self.inp = nn.Linear(widths[-1] + self.query_dim, width)
        self.blocks = nn.Sequential(*[ResidualBlock(width) for _ in range(n_blocks)])
        self.out = nn.Linear(width, 1)

    def _grid(self, z: torch.Tensor) -> torch.Tensor:
        """z (B, L) -> features (B, F, R, R, R)."""
        h = linear_per_row(self.latent_scale * z, self.to_grid.weight, self.to_grid.bias)
        h = h.view(len(z), self.base_channels, BASE_RESOLUTION, BASE_RESOLUTION, BASE_RESOLUTION)
        for up in self.upsample:
            h = up(torch.relu(h))
        return h

    def condition(self, z: torch.Tensor) -> torch.Tensor:
        """z (B, L) -> feature grids (B, F, R, R, R). In evaluation one shape at a time, so a shape's
        grid never depends on its batch-mates (`priors/per_shape_linear.py`); batched in training."""
        if self.training:
            return self._grid(z)
        return torch.cat([self._grid(row) for row in z.split(1)])

    def from_condition(self, c: torch.Tensor, queries: torch.Tensor) -> torch.Tensor:
        """c (B, F, R, R, R) from `condition`, queries (B, Q, 3) -> signed distance (B, Q).
        grid_sample reads query (x, y, z) at grid axes (W, H, D), one fixed layout the convolutions learn."""
        where = (queries / self.extent).unsqueeze(2).unsqueeze(2)               # (B, Q, 1, 1, 3)
        feats = F.grid_sample(c, where.to(c.dtype), mode="bilinear", padding_mode="border", align_corners=True)
        feats = feats.flatten(2).transpose(1, 2)                                 # (B, Q, F)
        h = self.inp(torch.cat([feats, fourier_features(queries, self.fourier_frequencies).to(feats.dtype)], dim=-1))
        return self.out(torch.relu_(self.blocks(h))).squeeze(-1)

    def forward(self, z: torch.Tensor, queries: torch.Tensor) -> torch.Tensor:
        return self.from_condition(self.condition(z), queries)
