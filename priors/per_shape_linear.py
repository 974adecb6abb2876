"""Linear layers over per-shape vectors whose rows never depend on their batch-mates.

A BLAS matrix product picks its kernel by the number of rows M, and kernels round differently:
measured here (torch 2.13 CPU), `nn.Linear(128, 128)` on one row of a 25-row batch differs from the
same row alone in the last bits for M <= 8. On the networks' wide layers (points, groups, grid
nodes: M in the thousands) every row is computed alike, but the layers on per-shape vectors
(the encoders' heads, the latent layer, the decoder's condition, f_R's head) see M = B, a batch of
containers. Their small differences reach the latent, which the BatchNorm'd latent scale then
amplifies ~100x, so a container's candidate mask could depend on which containers it was scored
with. These layers therefore run one row at a time: every row goes through the very call it
would get alone (B = 1 is unchanged), at the cost of B tiny calls per layer.
"""
from __future__ import annotations

import torch
from torch import nn
from torch.nn import functional as F


def linear_per_row(x: torch.Tensor, weight: torch.Tensor, bias: torch.Tensor | None = None) -> torch.Tensor:
    """F.linear on each row of x (B, in) alone -> (B, out), the same bits as a batch of one.

    Runs of equal consecutive rows are computed once: a ragged grid evaluation passes each
    shape's latent once per query (thousands of copies, grouped by shape)."""
    if x.dim() != 2 or x.shape[0] <= 1:
        return F.linear(x, weight, bias)
    first = torch.ones(x.shape[0], dtype=torch.bool, device=x.device)
    first[1:] = (x[1:] != x[:-1]).any(1)
    if not bool(first.all()):
        return linear_per_row(x[first], weight, bias)[first.cumsum(0) - 1]
    return torch.cat([F.linear(row, weight, bias) for row in x.split(1)])


class PerShapeLinear(nn.Linear):
    """`nn.Linear` (same parameters and state dict) that runs `linear_per_row` on (B, in) inputs."""

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return linear_per_row(x, self.weight, self.bias)
