"""EFEM-style "DecoderCat": an MLP over concat(z, xyz) with pre-activation residual blocks."""
from __future__ import annotations

import torch
from torch import nn


class ResidualBlock(nn.Module):
    def __init__(self, width: int):
        super().__init__()
        self.fc1, self.fc2 = nn.Linear(width, width), nn.Linear(width, width)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return x + self.fc2(torch.relu(self.fc1(torch.relu(x))))


class SDFDecoder(nn.Module):
    """(z (B, L), queries (B, Q, 3)) -> signed distance (B, Q); no output clamp."""

    def __init__(self, latent_dim: int, width: int = 256, n_blocks: int = 5):
        super().__init__()
        self.inp = nn.Linear(latent_dim + 3, width)
        self.blocks = nn.Sequential(*[ResidualBlock(width) for _ in range(n_blocks)])
        self.out = nn.Linear(width, 1)

    def forward(self, z: torch.Tensor, queries: torch.Tensor) -> torch.Tensor:
        zq = z.unsqueeze(1).expand(-1, queries.shape[1], -1)
        h = self.blocks(self.inp(torch.cat([zq, queries], dim=-1)))
        return self.out(torch.relu(h)).squeeze(-1)
