"""Room structure: the large planes of a scene (floor, walls), found without labels.

Our option (`rl.container.structure.distance`, off by default as in the paper). Measured on the
transformer's buffer of a quick run with the cap, flatness and floor checks, most wrong masks
were an object plus wall points. The same masks with their ground-truth background points
removed (a one-off script) would match an object 2.1x as often. Containers therefore leave out
the structure's points, as they leave out the floor with `floor_margin`.

Planes come from open3d's RANSAC (`segment_plane`), fitted over and over on the points not yet
taken. A plane counts as structure while it holds at least `min_fraction` of the scene's points
and its inliers span at least `min_extent` horizontally. The first plane that fails either test
ends the search: after the floor and walls, RANSAC starts fitting thin slabs through several
objects at once. Those slabs span the room but hold only a few percent of the points. open3d's
random generator is seeded, but its RANSAC spreads the iterations over threads, and the same
points and seed can give different planes from call to call (measured in docs/pipeline.md).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import open3d as o3d


@dataclass(frozen=True)
class StructurePlanes:
    """distance: inlier distance to a plane (m); min_fraction: least share of the scene's points per
    plane; min_extent: least horizontal span of a plane's inliers (m); max_planes: most planes."""

    distance: float = 0.02
    min_fraction: float = 0.05
    min_extent: float = 1.5
    max_planes: int = 8
    ransac_iterations: int = 1000

    def __post_init__(self):
        if not self.distance > 0 or not 0 < self.min_fraction < 1 or self.max_planes < 1:
            raise ValueError(f"bad structure-plane settings: {self}")

    def mask(self, points: np.ndarray, seed: int = 0) -> np.ndarray:
        """points (N, 3) -> (N,) bool, True on the structure planes."""
        points = np.asarray(points, dtype=np.float64)
        if points.ndim != 2 or points.shape[1] != 3 or not np.isfinite(points).all():
            raise ValueError(f"structure planes need finite (N, 3) points, got shape {points.shape}")
        structure = np.zeros(len(points), dtype=bool)
        rest = np.arange(len(points))
        o3d.utility.random.seed(int(seed) % 2**31)
        for _ in range(self.max_planes):
            if len(rest) < max(3, self.min_fraction * len(points)):
                break
            cloud = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(points[rest]))
            _, inliers = cloud.segment_plane(self.distance, 3, self.ransac_iterations)
            inliers = rest[np.asarray(inliers, dtype=np.int64)]
            span = float(np.ptp(points[inliers, :2], axis=0).max()) if len(inliers) else 0.0
            if len(inliers) < self.min_fraction * len(points) or span < self.min_extent:
                break
            structure[inliers] = True
            rest = rest[~structure[rest]]
        return structure
