"""Shape reconstruction from a latent: its SDF on an exact grid, then dense surface samples
(src/geometry/mesh_extraction.py)."""
from __future__ import annotations

import numpy as np
import torch

from priors.shape_prior import ShapePrior
from src.core.device import to_numpy
from src.geometry.mesh_extraction import grid_points, surface_of_volume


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
