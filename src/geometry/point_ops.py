"""Farthest point sampling and ball query.

`farthest_point_sample`, `ball_query` and `gather` are plain, batched torch (no CUDA-only kernels),
written by hand because the installable implementations here (pytorch3d, pointnet2 ops) need compiled
CUDA extensions; these run anywhere torch does and match a brute-force loop exactly. They serve the
networks. `farthest_point_indices` is open3d's sampler on one numpy cloud, for data generation.
"""
from __future__ import annotations

import numpy as np
import torch


def farthest_point_sample(xyz: torch.Tensor, m: int, valid: torch.Tensor | None = None) -> torch.Tensor:
    """Indices (B, m) of m farthest points of xyz (B, N, 3), starting from the first valid point.

    `valid` (B, N) bool marks real points of padded clouds; padding is never picked unless a
    cloud has fewer than m valid points, in which case valid indices repeat.

    The loop is dispatch-bound (m steps of a few small ops), so each step runs in place on
    preallocated (B, 3, N) planar buffers: the same arithmetic as the brute-force reference,
    bit for bit, at about a third of the cost of the (B, N, 3) form on a batch of 25 clouds.
    """
    b, n, _ = xyz.shape
    if valid is None:
        valid = torch.ones(b, n, dtype=torch.bool, device=xyz.device)
    zero = torch.zeros((), dtype=xyz.dtype, device=xyz.device)
    planar = torch.where(valid.unsqueeze(-1), xyz, zero).transpose(1, 2).contiguous()  # (B, 3, N)
    # padding starts at -1 and stays there: min(-1, d) = -1 for every distance d >= 0
    dist = torch.full((b, n), float("inf"), device=xyz.device, dtype=xyz.dtype).masked_fill_(~valid, -1.0)
    idx = torch.empty(m, b, dtype=torch.long, device=xyz.device)  # rows: contiguous writes
    current = valid.to(torch.uint8).argmax(dim=1)  # first valid point
    diff, d = torch.empty_like(planar), torch.empty_like(dist)
    best = torch.empty(b, dtype=xyz.dtype, device=xyz.device)
    # two spellings of one step, bit for bit the same (tested): on wide batches explicit adds
    # (dx² + dy² + dz², the order torch.sum uses over the axis) and torch.max (argmax's
    # first-maximum rule) cost 30% less per step (measured on 25 x 1024); on one cloud, where each
    # op is dispatch-bound, torch.sum and argmax are the cheaper calls
    wide = b * n >= 8192
    for i in range(m):
        idx[i] = current
        centre = planar.gather(2, current.view(b, 1, 1).expand(b, 3, 1))  # (B, 3, 1)
        torch.sub(planar, centre, out=diff).square_()
        if wide:
            torch.add(diff[:, 0], diff[:, 1], out=d).add_(diff[:, 2])
            torch.minimum(dist, d, out=dist)
            torch.max(dist, 1, out=(best, current))
        else:
            torch.sum(diff, 1, out=d)
            torch.minimum(dist, d, out=dist)
            current = dist.argmax(dim=1)
    return idx.t()


def ball_query(xyz: torch.Tensor, centres: torch.Tensor, radius: float, k: int,
               valid: torch.Tensor | None = None) -> torch.Tensor:
    """Indices (B, M, k) of up to k points of xyz (B, N, 3) within `radius` of each centre (B, M, 3).

    Neighbours are taken in index order (as PointNet++); rows with fewer than k are padded with
    their first neighbour, rows with none with the nearest valid point.

    The members come from `nonzero` of the (B, M, N) in-ball mask, whose row-major order lists
    each ball's points in index order; only the first k per ball are kept (no sort over N).
    """
    b, n, _ = xyz.shape
    m = centres.shape[1]
    d2 = torch.cdist(centres, xyz).square_()  # (B, M, N); in place: the same bits as ** 2
    inside = d2 <= radius * radius
    if valid is not None:
        inside &= valid.unsqueeze(1)
    bi, mi, ni = inside.nonzero(as_tuple=True)
    ball = bi * m + mi                                                  # (nnz,) flat ball of each member
    counts = torch.bincount(ball, minlength=b * m)
    rank = torch.arange(len(ball), device=xyz.device) - (counts.cumsum(0) - counts)[ball]
    first = rank < k
    out = torch.empty(b * m, k, dtype=torch.long, device=xyz.device)
    out[ball[first], rank[first]] = ni[first]
    empty = counts == 0
    head = torch.empty(b * m, dtype=torch.long, device=xyz.device)
    head[~empty] = out[~empty, 0]
    if empty.any():  # no point in the ball: the nearest valid one
        d2_empty = d2.reshape(b * m, n)[empty]
        if valid is not None:
            d2_empty = d2_empty.masked_fill(~valid.repeat_interleave(m, 0)[empty], float("inf"))
        head[empty] = d2_empty.argmin(-1)
    slot = torch.arange(k, device=xyz.device)
    out = torch.where(slot < counts.clamp_max(k).unsqueeze(1), out, head.unsqueeze(1))
    return out.reshape(b, m, k)


def gather(x: torch.Tensor, idx: torch.Tensor) -> torch.Tensor:
    """x (B, N, C) gathered at idx (B, ...) -> (B, ..., C)."""
    b = x.shape[0]
    flat = idx.reshape(b, -1)
    out = torch.gather(x, 1, flat.unsqueeze(-1).expand(-1, -1, x.shape[-1]))
    return out.reshape(*idx.shape, x.shape[-1])


def farthest_point_indices(points: np.ndarray, n: int) -> np.ndarray:
    """Indices (n,) of a farthest-point subset (open3d's sampler, mapped back by exact lookup)."""
    import open3d as o3d   # here, not at the top: the networks' FPS above needs neither (inference start-up)
    from scipy.spatial import cKDTree

    cloud = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(points.astype(np.float64)))
    picked = np.asarray(cloud.farthest_point_down_sample(int(n)).points)
    _, idx = cKDTree(points).query(picked)
    return np.asarray(idx, dtype=np.int64)
