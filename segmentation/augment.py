"""Training augmentations of a scene cloud: z-rotation, flips, scaling, xy shift (config `seg.augment`)."""
from __future__ import annotations

import numpy as np


def augment_points(points: np.ndarray, rng: np.random.Generator, cfg) -> np.ndarray:
    """points (N, 3) -> (N, 3) float32, transformed about the scene's xy centre; labels are unchanged.

    cfg: `z_rotation` (uniform angle), `flips` (x and y each with p 0.5), `scale` [lo, hi]
    (one isotropic factor), `xy_shift` (uniform in [-s, s] per axis).
    """
    centre = np.array([*(points[:, :2].min(0) + points[:, :2].max(0)) / 2, 0.0])
    p = points.astype(np.float64) - centre
    if cfg.z_rotation:
        a = rng.uniform(-np.pi, np.pi)
        c, s = np.cos(a), np.sin(a)
        p[:, :2] = p[:, :2] @ np.array([[c, s], [-s, c]])
    if cfg.flips:
        for axis in (0, 1):
            if rng.random() < 0.5:
                p[:, axis] = -p[:, axis]
    lo, hi = cfg.scale
    p *= rng.uniform(float(lo), float(hi))
    shift = float(cfg.xy_shift)
    p[:, :2] += rng.uniform(-shift, shift, size=2)
    return (p + centre).astype(np.float32)
