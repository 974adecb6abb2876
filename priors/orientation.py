"""Orientation module f_R: regresses (yaw, pitch, roll) of an object cloud w.r.t. the canonical pose."""
from __future__ import annotations

import torch
from torch import nn

from priors.encoder import PointEncoder, mlp
from priors.rotation import canonicalise, wrap_angle


class OrientationNet(nn.Module):
    """Encoder + MLP. Each angle is read from a (sin, cos) pair so the output has no seam at ±180°."""

    def __init__(self, encoder: PointEncoder, hidden: int = 128):
        super().__init__()
        self.encoder = encoder
        self.head = mlp([encoder.out_dim, hidden, 6], last_act=False)

    def forward(self, points: torch.Tensor, valid: torch.Tensor | None = None) -> torch.Tensor:
        """points (B, N, 3), centred -> angles (B, 3) in [-pi, pi)."""
        sc = self.head(self.encoder(points, valid)).reshape(-1, 3, 2)
        return torch.atan2(sc[..., 0], sc[..., 1])


def orientation_loss(pred: torch.Tensor, target: torch.Tensor, points: torch.Tensor | None = None) -> torch.Tensor:
    """L1 on wrapped angle differences (B, 3); with `points` (B, N, 3, observed) adds the mean L2
    distance between the points canonicalised by the true and by the predicted angles."""
    loss = wrap_angle(pred - target).abs().mean()
    if points is not None:
        loss = loss + (canonicalise(points, pred) - canonicalise(points, target)).norm(dim=-1).mean()
    return loss
