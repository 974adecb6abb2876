"""The interface every object shape offers, procedural or loaded from a mesh."""
from __future__ import annotations

import numpy as np
import trimesh


class Shape:
    """An object in the canonical frame (z up, front -y, centred, largest bbox side 1).

    Subclasses: `PartShape` (procedural, exact union SDF) and `MeshShape` (ShapeNet meshes).
    """

    category: str

    def sdf(self, points: np.ndarray) -> np.ndarray:
        """Signed distance (M,) at points (M, 3); negative inside."""
        raise NotImplementedError

    def sample_surface(self, n: int, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
        """n surface points and unit normals, (n, 3) each."""
        raise NotImplementedError

    def surface_area(self) -> float:
        raise NotImplementedError

    def mesh(self, resolution: int = 96) -> trimesh.Trimesh:
        raise NotImplementedError
