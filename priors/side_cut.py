"""Candidates cut by the container's side: our option `rl.reward.side` (off in the paper).

The container is a vertical cylinder; the env hands the priors service its points relative to
the cylinder's axis (x, y) and the floor (z). An object the side cuts through leaves a candidate
whose points crowd against the side: measured on the quick rooms, candidates with >= 5% of their
points within 5 cm of the side were 85% of the positives holding only 50-90% of their object and
13% of those holding it whole (docs/measurements/stage2.md). The check is the share of points in
that band, the cap check's counterpart for the cylinder's wall.
"""
from __future__ import annotations

import numpy as np


def side_share(points: np.ndarray, radius: float, margin: float) -> float:
    """points (M, 3) relative to the container's axis, radius its C_d -> the share of them
    within `margin` of its side (0 for no points)."""
    if len(points) == 0:
        return 0.0
    r = np.linalg.norm(np.asarray(points, dtype=np.float64)[:, :2], axis=1)
    return float(np.mean(r >= float(radius) - float(margin)))
