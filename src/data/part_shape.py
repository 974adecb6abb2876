"""A shape as a union of primitives, normalised to the canonical frame.

Canonical frame (every object of the project): z up, the object's front faces -y, the
bounding box centred at the origin and its largest side equal to 1.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import trimesh

from src.data.primitives import Primitive
from src.data.shape_base import Shape


@dataclass
class PartShape(Shape):
    """Union of primitives (given in any units), exposed in the canonical normalised frame."""

    category: str
    parts: list[Primitive]
    variant: str = ""
    params: dict = field(default_factory=dict)

    def __post_init__(self) -> None:
        lo, hi = self._raw_aabb(np.eye(3))
        self.extent = float((hi - lo).max())    # the largest side as built (metres), before normalising to 1
        scale = 1.0 / self.extent
        offset = -scale * (lo + hi) / 2
        self.parts = [p.transformed(scale, offset) for p in self.parts]
        self._areas = np.array([p.area for p in self.parts])
        self._surface_area: float | None = None

    def sdf(self, points: np.ndarray) -> np.ndarray:
        """Union SDF at canonical points (M, 3) -> (M,) float64: exact outside, a bound inside."""
        points = np.asarray(points, dtype=float)
        d = self.parts[0].sdf(points)
        for part in self.parts[1:]:
            np.minimum(d, part.sdf(points), out=d)
        return d

    def _visible(self, points: np.ndarray, normals: np.ndarray, owner: int, step: float = 1e-4) -> np.ndarray:
        """Samples of part `owner` on the union's outer surface: not inside another part, and
        not on a face glued to another part (a small step outwards must leave the union)."""
        ahead = points + step * normals
        keep = np.ones(len(points), dtype=bool)
        for j, part in enumerate(self.parts):
            if j != owner:
                keep &= (part.sdf(points) >= -1e-6) & (part.sdf(ahead) > 0)
        return keep

    def sample_surface(self, n: int, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
        """n points uniform over the union's outer surface and their normals, (n, 3) each."""
        points, normals, have = [], [], 0
        probs = self._areas / self._areas.sum()
        while have < n:
            want = int((n - have) * 1.3) + 16
            owner = rng.choice(len(self.parts), size=want, p=probs)
            for i in np.unique(owner):
                k = int((owner == i).sum())
                p, nrm = self.parts[i].sample_surface(k, rng)
                keep = self._visible(p, nrm, i)
                points.append(p[keep])
                normals.append(nrm[keep])
                have += int(keep.sum())
        points, normals = np.concatenate(points), np.concatenate(normals)
        pick = rng.permutation(len(points))[:n]
        return points[pick], normals[pick]

    def surface_area(self) -> float:
        """Outer surface area of the union (primitive areas times the visible fraction)."""
        if self._surface_area is None:
            rng = np.random.default_rng(1)
            visible = 0.0
            for i, part in enumerate(self.parts):
                p, nrm = part.sample_surface(2000, rng)
                visible += part.area * self._visible(p, nrm, i).mean()
            self._surface_area = float(visible)
        return self._surface_area

    def _raw_aabb(self, rotation: np.ndarray) -> np.ndarray:
        boxes = np.stack([p.aabb(rotation) for p in self.parts])
        return np.stack([boxes[:, 0].min(axis=0), boxes[:, 1].max(axis=0)])

    def bounds(self, rotation: np.ndarray | None = None) -> np.ndarray:
        """Exact (2, 3) min/max corners of the canonical shape, optionally rotated about the origin
        (the union's box is the union of its parts' exact boxes)."""
        return self._raw_aabb(np.eye(3) if rotation is None else rotation)

    def mesh(self, resolution: int = 96) -> trimesh.Trimesh:
        from src.geometry.mesh_extraction import mesh_from_sdf

        return mesh_from_sdf(self.sdf, resolution=resolution, extent=0.55)
