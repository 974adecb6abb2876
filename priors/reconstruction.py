"""Shape reconstruction from a latent: SDF on an exact grid, marching cubes, dense surface samples."""
from __future__ import annotations

import numpy as np
import torch
import trimesh
from scipy.spatial import cKDTree

from priors.shape_prior import ShapePrior
from src.core.device import to_numpy
from src.data.mesh_extraction import grid_points, mesh_from_volume


@torch.no_grad()
def sdf_volume(prior: ShapePrior, z: torch.Tensor, resolution: int, extent: float, chunk: int = 65536) -> np.ndarray:
    """SDF of latent z (L,) on `grid_points(resolution, extent)` -> (R, R, R) numpy array."""
    pts, _ = grid_points(resolution, extent)
    q = torch.from_numpy(pts).float().to(z.device)
    values = [prior.sdf(z[None], q[i:i + chunk][None])[0] for i in range(0, len(q), chunk)]
    return to_numpy(torch.cat(values).reshape(resolution, resolution, resolution))


def reconstruct_surface(prior: ShapePrior, z: torch.Tensor, resolution: int, extent: float, n_samples: int,
                        seed: int = 0) -> np.ndarray | None:
    """Dense surface samples (n_samples, 3) of the shape decoded from z, or None when the SDF has
    no zero crossing in the grid (no shape to compare against)."""
    return surface_of_volume(sdf_volume(prior, z, resolution, extent), extent, n_samples, seed)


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


def chamfer_distance(a: np.ndarray, b: np.ndarray) -> float:
    """Two-sided Chamfer distance: the mean of the two mean nearest-neighbour distances (unsquared)."""
    da, _ = cKDTree(b).query(a)
    db, _ = cKDTree(a).query(b)
    return float(0.5 * (da.mean() + db.mean()))
