"""Room structure: the large planes of a scene (floor, walls), found without labels.

Our option (`rl.container.structure.distance`, off by default as in the paper). Measured on the
transformer's buffer of a quick run with the cap, flatness and floor checks, most wrong masks
were an object plus wall points. The same masks with their ground-truth background points
removed (a one-off script) would match an object 2.1x as often. Containers therefore leave out
the structure's points, as they leave out the floor with `floor_margin`.

Planes come from RANSAC, fitted over and over on the points not yet taken. A plane counts as
structure while it holds at least `min_fraction` of the scene's points and its inliers span at least
`min_extent` horizontally. The first plane that fails either test ends the search: after the floor
and walls, RANSAC starts fitting thin slabs through several objects at once. Those slabs span the
room but hold only a few percent of the points.

The RANSAC is written here in numpy rather than taken from open3d's `segment_plane`: open3d spreads
its iterations over threads, so the same points and seed gave different planes from call to call
(5 of 20 demo rooms, docs/pipeline.md), and with them the RL runs that use them. Here every
candidate plane is drawn from one seeded generator and scored with elementwise arithmetic, so the
mask is a pure function of the points and the seed.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class StructurePlanes:
    """distance: inlier distance to a plane (m); min_fraction: least share of the scene's points per
    plane; min_extent: least horizontal span of a plane's inliers (m); max_planes: most planes;
    ransac_iterations: candidate planes per fit; score_points: random points the candidates are
    counted on (the best is then counted on all points)."""

    distance: float = 0.02
    min_fraction: float = 0.05
    min_extent: float = 1.5
    max_planes: int = 8
    ransac_iterations: int = 1000
    score_points: int = 4096

    def __post_init__(self):
        if not self.distance > 0 or not 0 < self.min_fraction < 1 or self.max_planes < 1:
            raise ValueError(f"bad structure-plane settings: {self}")

    def mask(self, points: np.ndarray, seed: int = 0) -> np.ndarray:
        """points (N, 3) -> (N,) bool, True on the structure planes."""
        return plane_mask(points, self.fit(points, seed), self.distance)

    def fit(self, points: np.ndarray, seed: int = 0) -> np.ndarray:
        """points (N, 3) -> the structure planes (P, 4) float64, P <= max_planes, rows (n_x, n_y,
        n_z, offset): a point p is on a plane when |n . p + offset| < distance (`plane_mask`)."""
        points = np.asarray(points, dtype=np.float64)
        if points.ndim != 2 or points.shape[1] != 3 or not np.isfinite(points).all():
            raise ValueError(f"structure planes need finite (N, 3) points, got shape {points.shape}")
        structure = np.zeros(len(points), dtype=bool)
        rest = np.arange(len(points))
        rng = np.random.default_rng(int(seed))
        planes = []
        for _ in range(self.max_planes):
            if len(rest) < max(3, self.min_fraction * len(points)):
                break
            found, plane = self._plane_inliers(points[rest], rng)
            inliers = rest[found]
            span = float(np.ptp(points[inliers, :2], axis=0).max()) if len(inliers) else 0.0
            if len(inliers) < self.min_fraction * len(points) or span < self.min_extent:
                break
            structure[inliers] = True
            planes.append(plane)
            rest = rest[~structure[rest]]
        return np.asarray(planes, dtype=np.float64).reshape(-1, 4)

    def _plane_inliers(self, points: np.ndarray, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
        """points (M, 3) -> (M,) bool, the inliers of the best of `ransac_iterations` planes through
        three random points, refitted by least squares on its inliers; and that plane (4,)."""
        scored = points[rng.choice(len(points), size=min(len(points), self.score_points), replace=False)]
        triples = points[rng.integers(0, len(points), size=(self.ransac_iterations, 3))]  # (K, 3, 3)
        normals = np.cross(triples[:, 1] - triples[:, 0], triples[:, 2] - triples[:, 0])
        length = np.linalg.norm(normals, axis=1)
        keep = length > 1e-12                       # three collinear or repeated points: no plane
        if not keep.any():
            return np.zeros(len(points), dtype=bool), np.zeros(4)
        normals = normals[keep] / length[keep, None]
        offsets = -(normals * triples[keep, 0]).sum(axis=1)
        counts = np.zeros(len(normals), dtype=np.int64)
        for lo in range(0, len(normals), 64):      # (S, 64) distances at a time bound the memory
            distance = _plane_distance(scored, normals[lo:lo + 64], offsets[lo:lo + 64])
            counts[lo:lo + 64] = (distance < self.distance).sum(axis=0)
        best = int(np.argmax(counts))               # the first of the best, so ties are seeded too
        inliers = _plane_distance(points, normals[best:best + 1], offsets[best:best + 1])[:, 0] < self.distance
        centre = points[inliers].mean(axis=0)
        normal = np.linalg.eigh(np.cov((points[inliers] - centre).T))[1][:, :1].T   # least-variance axis
        offset = -(normal @ centre)
        refit = _plane_distance(points, normal, offset)[:, 0] < self.distance
        if refit.sum() >= inliers.sum():
            return refit, np.r_[normal[0], offset]
        return inliers, np.r_[normals[best], offsets[best]]


def plane_mask(points: np.ndarray, planes: np.ndarray, distance: float) -> np.ndarray:
    """points (N, 3), planes (P, 4) of `StructurePlanes.fit` -> (N,) bool: within `distance` of a
    plane. Each point's test is the fit's own, so this is the mask the fit took out, point for point."""
    points, planes = np.asarray(points, dtype=np.float64), np.asarray(planes, dtype=np.float64).reshape(-1, 4)
    return (_plane_distance(points, planes[:, :3], planes[:, 3]) < distance).any(axis=1)


def _plane_distance(points: np.ndarray, normals: np.ndarray, offsets: np.ndarray) -> np.ndarray:
    """points (M, 3), unit normals (K, 3), offsets (K,) -> (M, K) distances to the planes. Written
    elementwise rather than as a matrix product, whose summation order may follow the BLAS threads."""
    return np.abs(points[:, :1] * normals[:, 0] + points[:, 1:2] * normals[:, 1]
                  + points[:, 2:] * normals[:, 2] + offsets)
