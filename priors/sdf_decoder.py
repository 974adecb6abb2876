"""EFEM-style "DecoderCat": an MLP over concat(z, xyz) with pre-activation residual blocks."""
from __future__ import annotations

import math

import torch
from torch import nn

from priors.per_shape_linear import linear_per_row


class ResidualBlock(nn.Module):
    def __init__(self, width: int):
        super().__init__()
        self.fc1, self.fc2 = nn.Linear(width, width), nn.Linear(width, width)

    def forward(self, x: torch.Tensor) -> torch.Tensor:  # in place on fresh tensors only: x stays intact
        return self.fc2(torch.relu_(self.fc1(torch.relu(x)))).add_(x)


def fourier_features(xyz: torch.Tensor, n_frequencies: int) -> torch.Tensor:
    """xyz (..., 3) -> (..., 3 + 6 n_frequencies): xyz, then sin and cos of 2^k pi xyz, k < n."""
    if n_frequencies == 0:
        return xyz
    scales = math.pi * 2.0 ** torch.arange(n_frequencies, dtype=xyz.dtype, device=xyz.device)
    angles = (xyz.unsqueeze(-1) * scales).flatten(-2)                # (..., 3 n)
    return torch.cat([xyz, angles.sin(), angles.cos()], dim=-1)


class SDFDecoder(nn.Module):
    """(z (B, L), queries (B, Q, 3)) -> signed distance (B, Q); no output clamp.

    `fourier_frequencies` > 0 feeds a Fourier encoding of xyz instead of raw xyz (our option,
    not the paper's): a ReLU MLP on raw coordinates learns sharp SDFs very slowly (spectral
    bias), which matters on a CPU budget. 0 is the paper's decoder.
    `latent_scale` multiplies z before the concatenation (1 = paper). An encoder's z has unit-size
    entries in 128 dimensions against 3 small coordinates, so at initialisation the first layer
    sees almost only z; measured here, with scale 1 the decoder could not even overfit one batch in
    300 steps, with 0.1 it could (DeepSDF starts its codes near zero for the same reason).
    """

    def __init__(self, latent_dim: int, width: int = 256, n_blocks: int = 5, fourier_frequencies: int = 0,
                 latent_scale: float = 1.0):
        super().__init__()
        self.fourier_frequencies, self.latent_scale = int(fourier_frequencies), float(latent_scale)
        self.query_dim = 3 + 6 * self.fourier_frequencies
        self.inp = nn.Linear(latent_dim + self.query_dim, width)
        self.blocks = nn.Sequential(*[ResidualBlock(width) for _ in range(n_blocks)])
        self.out = nn.Linear(width, 1)

    def condition(self, z: torch.Tensor) -> torch.Tensor:
        """z (B, L) -> the first layer's latent part plus its bias (B, width).

        The first layer sees concat(z, enc(xyz)), so it splits into W_z z + b, once per shape,
        and W_x enc(xyz) per query: a volume of R^3 queries never multiplies z again."""
        w_z = self.inp.weight[:, :self.inp.in_features - self.query_dim]
        return linear_per_row(self.latent_scale * z, w_z, self.inp.bias)  # rows independent of the batch

    def from_condition(self, c: torch.Tensor, queries: torch.Tensor) -> torch.Tensor:
        """c (B, width) from `condition`, queries (B, Q, 3) -> signed distance (B, Q)."""
        w_x = self.inp.weight[:, self.inp.in_features - self.query_dim:]
        h = nn.functional.linear(fourier_features(queries, self.fourier_frequencies), w_x).add_(c.unsqueeze(1))
        return self.out(torch.relu_(self.blocks(h))).squeeze(-1)

    def forward(self, z: torch.Tensor, queries: torch.Tensor) -> torch.Tensor:
        return self.from_condition(self.condition(z), queries)
