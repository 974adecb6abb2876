"""Partial views of an object by ray casting its mesh from random viewpoints (open3d)."""
from __future__ import annotations

import math

import numpy as np
import open3d as o3d


class ViewRenderer:
    """Casts pinhole-camera rays at one mesh; reuse it for many views of the same object."""

    def __init__(self, vertices: np.ndarray, faces: np.ndarray):
        self.scene = o3d.t.geometry.RaycastingScene()
        self.scene.add_triangles(o3d.core.Tensor(np.asarray(vertices, np.float32)),
                                 o3d.core.Tensor(np.asarray(faces, np.uint32)))

    def view(self, eye: np.ndarray, image_size: int, fov_deg: float) -> np.ndarray:
        """Surface points (M, 3) seen from `eye` looking at the origin, z up."""
        rays = o3d.t.geometry.RaycastingScene.create_rays_pinhole(
            fov_deg=float(fov_deg), center=[0.0, 0.0, 0.0], eye=[float(v) for v in eye], up=[0.0, 0.0, 1.0],
            width_px=int(image_size), height_px=int(image_size))
        hits = self.scene.cast_rays(rays)
        t = hits["t_hit"].numpy().reshape(-1)
        r = rays.numpy().reshape(-1, 6)
        ok = np.isfinite(t)
        return (r[ok, :3] + r[ok, 3:] * t[ok, None]).astype(np.float32)


def random_viewpoints(rng: np.random.Generator, n: int, distance: tuple[float, float],
                      elevation_deg: tuple[float, float] = (-10.0, 60.0)) -> np.ndarray:
    """n camera positions (n, 3) on spheres around the origin, mostly from above."""
    azimuth = rng.uniform(0, 2 * math.pi, n)
    elevation = np.radians(rng.uniform(*elevation_deg, n))
    radius = rng.uniform(*distance, n)
    return np.stack([radius * np.cos(elevation) * np.cos(azimuth), radius * np.cos(elevation) * np.sin(azimuth),
                     radius * np.sin(elevation)], axis=1)


def partial_point_cloud(renderer: ViewRenderer, rng: np.random.Generator, n_points: int, min_views: int,
                        max_views: int, image_size: int, fov_deg: float, distance) -> np.ndarray:
    """Union of 1..12 random views, resampled to exactly n_points (n_points, 3)."""
    n_views = int(rng.integers(min_views, max_views + 1))
    clouds = [renderer.view(eye, image_size, fov_deg) for eye in random_viewpoints(rng, n_views, tuple(distance))]
    points = np.concatenate(clouds)
    while len(points) == 0:  # every view missed (tiny object far away): look again from closer
        points = renderer.view(random_viewpoints(rng, 1, (1.2, 1.5))[0], image_size * 2, fov_deg)
    pick = rng.choice(len(points), size=n_points, replace=len(points) < n_points)
    return points[pick]
