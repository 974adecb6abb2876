"""Marching cubes on an exact grid, and dense surface samples of the mesh it gives.

The authors' code built grid coordinates with a true division of integer indices, which shears
the sample points; here every grid coordinate is `lo + index * spacing` exactly and the same
spacing is handed to scikit-image, so vertices land where the SDF was sampled.
"""
from __future__ import annotations

from typing import Callable

import numpy as np
import trimesh
from skimage import measure


def grid_points(resolution: int, extent: float) -> tuple[np.ndarray, float]:
    """Grid on [-extent, extent]^3: points (R^3, 3) in (i, j, k) C order, and the spacing."""
    axis = np.linspace(-extent, extent, resolution)
    spacing = 2.0 * extent / (resolution - 1)
    ii, jj, kk = np.meshgrid(axis, axis, axis, indexing="ij")
    return np.stack([ii.ravel(), jj.ravel(), kk.ravel()], axis=1), spacing


def mesh_from_sdf(sdf: Callable[[np.ndarray], np.ndarray], resolution: int = 96, extent: float = 0.55,
                  level: float = 0.0, chunk: int = 262144) -> trimesh.Trimesh:
    """Zero level set of `sdf` over [-extent, extent]^3 as a triangle mesh.

    Raises ValueError when the level set does not cross the grid (nothing to extract).
    """
    points, _ = grid_points(resolution, extent)
    values = np.concatenate([sdf(points[i:i + chunk]) for i in range(0, len(points), chunk)])
    return mesh_from_volume(values.reshape(resolution, resolution, resolution), extent, level)


def mesh_from_volume(volume: np.ndarray, extent: float, level: float = 0.0) -> trimesh.Trimesh:
    """Mesh of an SDF volume (R, R, R) sampled on `grid_points(R, extent)` (i, j, k = x, y, z)."""
    resolution = volume.shape[0]
    spacing = 2.0 * extent / (resolution - 1)
    if not (volume.min() < level < volume.max()):
        raise ValueError(f"the SDF does not cross level {level} inside [-{extent}, {extent}]^3")
    verts, faces, normals, _ = measure.marching_cubes(volume, level=level, spacing=(spacing,) * 3)
    verts = verts - extent
    # skimage's normals follow the descending gradient; an SDF grows outwards, so negate them
    return trimesh.Trimesh(vertices=verts, faces=faces, vertex_normals=-normals, process=False)


def surface_of_volume(volume: np.ndarray, extent: float, n_samples: int, seed: int = 0) -> np.ndarray | None:
    """Dense surface samples (n_samples, 3) of an SDF volume (R, R, R) on `grid_points(R, extent)`,
    or None when it has no zero crossing."""
    try:
        mesh = mesh_from_volume(volume, extent)
    except ValueError:
        return None
    if len(mesh.faces) == 0:
        return None
    points, _ = trimesh.sample.sample_surface(mesh, n_samples, seed=seed)
    return np.asarray(points, dtype=np.float32)
