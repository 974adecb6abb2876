"""Orientation module f_R: regresses (yaw, pitch, roll) of an object cloud w.r.t. the canonical pose."""
from __future__ import annotations

import torch
from torch import nn

from priors.encoder import PointEncoder, mlp
from priors.rotation import canonicalise, wrap_angle
from priors.symmetry import symmetric_targets


class OrientationNet(nn.Module):
    """Encoder + MLP. Each angle is read from a (sin, cos) pair so the output has no seam at ±180°."""

    def __init__(self, encoder: PointEncoder, hidden: int = 128):
        super().__init__()
        self.encoder = encoder
        self.head = mlp([encoder.out_dim, hidden, 6], last_act=False, per_shape=True)

    def sin_cos(self, points: torch.Tensor, valid: torch.Tensor | None = None) -> torch.Tensor:
        """points (B, N, 3), centred -> unnormalised (sin, cos) per angle (B, 3, 2)."""
        return self.head(self.encoder(points, valid)).reshape(-1, 3, 2)

    def forward(self, points: torch.Tensor, valid: torch.Tensor | None = None) -> torch.Tensor:
        """points (B, N, 3), centred -> angles (B, 3) in [-pi, pi)."""
        return angles_from_sin_cos(self.sin_cos(points, valid))


def angles_from_sin_cos(sc: torch.Tensor) -> torch.Tensor:
    return torch.atan2(sc[..., 0], sc[..., 1])


def orientation_loss(sc: torch.Tensor, target: torch.Tensor, points: torch.Tensor | None = None,
                     l1_weight: float = 1.0, yaw_turns: torch.Tensor | None = None) -> torch.Tensor:
    """Loss of predicted (sin, cos) pairs sc (B, 3, 2) against target angles (B, 3).

    `l1_weight` x L1 on the wrapped angle differences (the paper's loss) plus the squared error of
    the (sin, cos) pairs. Measured here: the wrapped L1 of atan2 outputs, alone or at weight 1,
    stalls at a constant prediction even when overfitting one batch (its gradient is badly
    conditioned while the pairs are near zero); at weight 0.1 beside the vector term it fits. Both
    terms vanish at the optimum. With `points` (B, N, 3, observed) it adds the authors' term: the mean
    L2 distance between the points canonicalised by the true and by the predicted angles.

    `yaw_turns` (B, 4) bool, our option `prior.orientation.symmetric_loss`: the quarter turns that
    map each object onto itself (`priors.symmetry`; turn 0 always set). Each sample's loss is then
    the smallest over the equivalent targets: a regression to the mean of a 180° twin's two answers
    points nowhere.
    """
    if yaw_turns is None:
        return _per_sample_loss(sc, target, points, l1_weight).mean()
    targets = symmetric_targets(target)                                           # (B, 4, 3)
    losses = torch.stack([_per_sample_loss(sc, targets[:, k], points, l1_weight) for k in range(targets.shape[1])], 1)
    return losses.masked_fill(~yaw_turns.to(losses.device), float("inf")).min(dim=1).values.mean()


def _per_sample_loss(sc: torch.Tensor, target: torch.Tensor, points: torch.Tensor | None, l1_weight: float) -> torch.Tensor:
    """orientation_loss's terms per sample: (B,)."""
    pred = angles_from_sin_cos(sc)
    target_sc = torch.stack([target.sin(), target.cos()], dim=-1)
    loss = l1_weight * wrap_angle(pred - target).abs().mean(-1) + (sc - target_sc).pow(2).sum(-1).mean(-1)
    if points is not None:
        loss = loss + (canonicalise(points, pred) - canonicalise(points, target)).norm(dim=-1).mean(-1)
    return loss
