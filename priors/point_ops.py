"""Farthest point sampling and ball query in plain, batched torch (no CUDA-only kernels).

Written by hand because the installable implementations here (pytorch3d, pointnet2 ops) need
compiled CUDA extensions; these run anywhere torch does and match a brute-force loop exactly.
"""
from __future__ import annotations

import torch


def farthest_point_sample(xyz: torch.Tensor, m: int, valid: torch.Tensor | None = None) -> torch.Tensor:
    """Indices (B, m) of m farthest points of xyz (B, N, 3), starting from the first valid point.

    `valid` (B, N) bool marks real points of padded clouds; padding is never picked unless a
    cloud has fewer than m valid points, in which case valid indices repeat.
    """
    b, n, _ = xyz.shape
    if valid is None:
        valid = torch.ones(b, n, dtype=torch.bool, device=xyz.device)
    dist = torch.full((b, n), float("inf"), device=xyz.device, dtype=xyz.dtype)
    dist = dist.masked_fill(~valid, -1.0)
    idx = torch.empty(b, m, dtype=torch.long, device=xyz.device)
    current = valid.float().argmax(dim=1)  # first valid point
    rows = torch.arange(b, device=xyz.device)
    for i in range(m):
        idx[:, i] = current
        d = ((xyz - xyz[rows, current].unsqueeze(1)) ** 2).sum(-1)
        dist = torch.where(valid, torch.minimum(dist, d), dist)
        current = dist.argmax(dim=1)
    return idx


def ball_query(xyz: torch.Tensor, centres: torch.Tensor, radius: float, k: int,
               valid: torch.Tensor | None = None) -> torch.Tensor:
    """Indices (B, M, k) of up to k points of xyz (B, N, 3) within `radius` of each centre (B, M, 3).

    Neighbours are taken in index order (as PointNet++); rows with fewer than k are padded with
    their first neighbour, rows with none with the nearest valid point.
    """
    b, n, _ = xyz.shape
    d2 = torch.cdist(centres, xyz) ** 2  # (B, M, N)
    if valid is not None:
        d2 = d2.masked_fill(~valid.unsqueeze(1), float("inf"))
    inside = d2 <= radius * radius
    order = torch.arange(n, device=xyz.device).expand_as(d2)
    keyed = torch.where(inside, order, torch.full_like(order, n))
    first = keyed.topk(min(k, n), dim=-1, largest=False).values  # (B, M, k) smallest indices in the ball
    nearest = d2.argmin(dim=-1, keepdim=True)
    head = torch.where(first[..., :1] < n, first[..., :1], nearest)
    first = torch.where(first < n, first, head)
    if first.shape[-1] < k:
        first = torch.cat([first, head.expand(*head.shape[:-1], k - first.shape[-1])], dim=-1)
    return first


def gather(x: torch.Tensor, idx: torch.Tensor) -> torch.Tensor:
    """x (B, N, C) gathered at idx (B, ...) -> (B, ..., C)."""
    b = x.shape[0]
    flat = idx.reshape(b, -1)
    out = torch.gather(x, 1, flat.unsqueeze(-1).expand(-1, -1, x.shape[-1]))
    return out.reshape(*idx.shape, x.shape[-1])
