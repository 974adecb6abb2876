"""PointNet++ set abstraction with a self-attention layer after each level, pooled to a vector."""
from __future__ import annotations

from typing import Sequence

import torch
from torch import nn

from priors.per_shape_linear import PerShapeLinear
from src.geometry.point_ops import ball_query, farthest_point_sample, gather


def mlp(dims: Sequence[int], last_act: bool = True, norm: bool = False, per_shape: bool = False) -> nn.Sequential:
    """Linear layers with ReLU between them; `norm` adds LayerNorm before each ReLU (it keeps the
    signal from fading through the stacked point MLPs; BatchNorm would couple samples).
    `per_shape`: for (B, C) per-shape vectors, rows computed one at a time (`priors/per_shape_linear.py`)."""
    layers: list[nn.Module] = []
    linear = PerShapeLinear if per_shape else nn.Linear
    for i in range(len(dims) - 1):
        layers.append(linear(dims[i], dims[i + 1]))
        if i < len(dims) - 2 or last_act:
            if norm:
                layers.append(nn.LayerNorm(dims[i + 1]))
            layers.append(nn.ReLU(inplace=True))
    return nn.Sequential(*layers)


class SetAbstraction(nn.Module):
    """FPS centroids -> ball-query groups -> shared 3-layer MLP on (offset / radius, features) -> max."""

    def __init__(self, npoint: int, radius: float, nsample: int, in_dim: int, width: int):
        super().__init__()
        self.npoint, self.radius, self.nsample = npoint, radius, nsample
        self.mlp = mlp([in_dim + 3, width // 2, width // 2, width], norm=True)

    def forward(self, xyz: torch.Tensor, feats: torch.Tensor | None, valid: torch.Tensor | None = None):
        """xyz (B, N, 3), feats (B, N, C) or None -> centroids (B, M, 3), features (B, M, width)."""
        m = min(self.npoint, xyz.shape[1])
        centre_idx = farthest_point_sample(xyz, m, valid)
        centres = gather(xyz, centre_idx)                                # (B, M, 3)
        group_idx = ball_query(xyz, centres, self.radius, self.nsample, valid)  # (B, M, K)
        offsets = (gather(xyz, group_idx) - centres.unsqueeze(2)) / self.radius  # (B, M, K, 3)
        grouped = offsets if feats is None else torch.cat([offsets, gather(feats, group_idx)], dim=-1)
        return centres, self.mlp(grouped).max(dim=2).values


class AttentionBlock(nn.Module):
    """Pre-norm self-attention + feed-forward over the centroids of one level."""

    def __init__(self, dim: int, heads: int):
        super().__init__()
        self.norm1, self.norm2 = nn.LayerNorm(dim), nn.LayerNorm(dim)
        self.attn = nn.MultiheadAttention(dim, heads, batch_first=True)
        self.ffn = mlp([dim, 2 * dim, dim], last_act=False)

    def forward(self, x: torch.Tensor) -> torch.Tensor:  # (B, M, C)
        h = self.norm1(x)
        x = x + self.attn(h, h, h, need_weights=False)[0]
        return x + self.ffn(self.norm2(x))


class PointEncoder(nn.Module):
    """Point cloud (B, N, 3) -> global feature (B, out_dim)."""

    def __init__(self, sa_npoints: Sequence[int], sa_radii: Sequence[float], sa_nsample: Sequence[int],
                 sa_widths: Sequence[int], attention_heads: int, out_dim: int):
        super().__init__()
        if not len(sa_npoints) == len(sa_radii) == len(sa_nsample) == len(sa_widths):
            raise ValueError("sa_npoints, sa_radii, sa_nsample and sa_widths must have the same length")
        self.levels = nn.ModuleList()
        self.attention = nn.ModuleList()
        in_dim = 3  # the first level groups absolute coordinates too: where a patch is matters
        for npoint, radius, nsample, width in zip(sa_npoints, sa_radii, sa_nsample, sa_widths):
            self.levels.append(SetAbstraction(npoint, radius, nsample, in_dim, width))
            self.attention.append(AttentionBlock(width, attention_heads))
            in_dim = width
        # PointNet++'s final "group all": each centroid's feature with its absolute position, so the
        # pooled vector knows where local shapes sit (what orientation needs)
        self.group_all = mlp([in_dim + 3, in_dim, in_dim], norm=True)
        self.head = mlp([in_dim, out_dim, out_dim], last_act=False, norm=True, per_shape=True)
        self.out_dim = out_dim

    def forward(self, xyz: torch.Tensor, valid: torch.Tensor | None = None) -> torch.Tensor:
        feats = xyz
        for level, attention in zip(self.levels, self.attention):
            xyz, feats = level(xyz, feats, valid)
            feats = attention(feats)
            valid = None  # centroids are always real points
        return self.head(self.group_all(torch.cat([xyz, feats], dim=-1)).max(dim=1).values)
