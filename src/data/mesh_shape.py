"""A `Shape` from a triangle mesh (ShapeNet and other CAD models)."""
from __future__ import annotations

import numpy as np
import open3d as o3d
import trimesh

from src.data.shape_base import Shape


def normalise_mesh(mesh: trimesh.Trimesh) -> trimesh.Trimesh:
    """Centre the bounding box at the origin and scale its largest side to 1 (a copy)."""
    mesh = mesh.copy()
    lo, hi = mesh.bounds
    mesh.apply_translation(-(lo + hi) / 2)
    mesh.apply_scale(1.0 / float((hi - lo).max()))
    return mesh


class MeshShape(Shape):
    """Canonical-frame mesh object. The SDF comes from open3d's raycasting scene: distances are
    exact; the sign (inside/outside by ray parity) is reliable only for closed meshes."""

    def __init__(self, mesh: trimesh.Trimesh, category: str, name: str = ""):
        self.mesh_ = mesh
        self.category = category
        self.variant = name
        self._scene = o3d.t.geometry.RaycastingScene()
        self._scene.add_triangles(o3d.core.Tensor(np.asarray(mesh.vertices, np.float32)),
                                  o3d.core.Tensor(np.asarray(mesh.faces, np.uint32)))

    def sdf(self, points: np.ndarray) -> np.ndarray:
        query = o3d.core.Tensor(np.asarray(points, np.float32))
        return self._scene.compute_signed_distance(query).numpy().astype(np.float64)

    def sample_surface(self, n: int, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
        points, faces = trimesh.sample.sample_surface(self.mesh_, n, seed=int(rng.integers(2**31)))
        return np.asarray(points), np.asarray(self.mesh_.face_normals[faces])

    def surface_area(self) -> float:
        return float(self.mesh_.area)

    def mesh(self, resolution: int = 96) -> trimesh.Trimesh:
        return self.mesh_
