"""The frame a scene is shown to the network in: its box found robustly, and the sizes it handles.

The backbone's input features are each point relative to the scene (xy from the centre of the
scene's box, z from its floor), and the head encodes positions within that box and attends to a
subset of the points. A plain bounding box lets a few stray points move that frame (10 points at
x = 1e6 in a 20000-point room shifted every feature by 500 km and wrecked the masks), so the box
is taken over the points that lie near the bulk of the scene (`near`): per axis, inside the
window from the 1st to the 99th percentile widened by `MARGIN` of its width on each side. A clean
scene has no point outside that window, so its box, and everything computed from it, is exactly
the bounding box's; a stray point far outside it moves nothing, and the head does not attend to
it (it is still given a mask score like every point).

Limits, each a one-line error before any work on the scene (docs/safety.md):
- `MAX_POINTS` points per scene: memory grows with the points. Inference makes its per-point
  mask features in chunks (segmentation/mask3d_head.py), so segmenting a dense 10-million-point
  scan with the shipped network on the CPU peaked at 4.7 GB (about 0.45 kB a point;
  benchmarks/bench_segment_cli.py); subsample larger scans first.
- `MAX_EXTENT` metres along any axis of that robust box: indoor scans span 5–50 m; a larger
  extent is a scene in other units (millimetres?) or not a room, where the 5 cm voxels of the
  network see only isolated points.
"""
from __future__ import annotations

import torch

from src.core.errors import GrabsError

QUANTILE = 0.01          # the window's percentiles: 1st and 99th
MARGIN = 0.1             # the window widened by this share of its width on each side
MAX_POINTS = 12_000_000
MAX_EXTENT = 200.0       # metres


def robust_box(points: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """One scene (N, 3) -> (near (N,) bool, lo (3,), hi (3,)): the points inside the percentile
    window (see the module docstring) and their bounding box, the plain one when all are near."""
    n = points.shape[0]
    k = int(QUANTILE * (n - 1))                          # kthvalue is 1-based: the k+1-th smallest and largest
    q_lo = points.kthvalue(k + 1, dim=0).values
    q_hi = points.kthvalue(n - k, dim=0).values
    pad = MARGIN * (q_hi - q_lo)
    near = ((points >= q_lo - pad) & (points <= q_hi + pad)).all(dim=1)
    kept = points[near] if not bool(near.all()) else points
    return near, kept.min(dim=0).values, kept.max(dim=0).values


def check_point_count(n_points: int) -> None:
    """A GrabsError when a scene has more than MAX_POINTS points."""
    if n_points > MAX_POINTS:
        raise GrabsError(f"scene has {n_points} points, more than the {MAX_POINTS} the network handles "
                         "(memory grows with the points): subsample it first")


def check_extent(lo: torch.Tensor, hi: torch.Tensor) -> None:
    """A GrabsError when a scene's robust box (lo, hi) spans more than MAX_EXTENT metres along an axis."""
    extent = (hi - lo).tolist()
    axis = max(range(3), key=lambda d: extent[d])
    if extent[axis] > MAX_EXTENT:
        raise GrabsError(f"scene spans {extent[axis]:.4g} m along {'xyz'[axis]} (its 1st-99th percentile box), more "
                         f"than the {MAX_EXTENT:g} m the network handles: are the coordinates in metres?")


def scene_relative_features(points: torch.Tensor, batch_index: torch.Tensor, n_scenes: int) -> torch.Tensor:
    """Default input features (N, 4): [x - cx, y - cy, z - z_min, 1] per scene.

    (cx, cy) is the centre of the scene's robust xy box and z_min its lowest point in that box, so
    the features do not change under the z-rotations, flips and xy shifts of the augmentation (up
    to the rotation of xy itself), height means height above the floor, and stray points far away
    leave them as they are. Each scene is checked against the size limits first.
    """
    refs = []
    for b in range(n_scenes):
        scene = points[batch_index == b]
        check_point_count(scene.shape[0])
        _, lo, hi = robust_box(scene)
        check_extent(lo, hi)
        refs.append(torch.cat([(lo[:2] + hi[:2]) / 2, lo[2:]]))
    ref = torch.stack(refs)                                                  # (B, 3)
    return torch.cat([points - ref[batch_index], points.new_ones(points.shape[0], 1)], dim=1)
