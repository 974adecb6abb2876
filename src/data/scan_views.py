"""Scan-like visibility for synthetic rooms (our option `data.rooms.scan_views`): a real scan holds only
the surfaces its camera saw, so no object undersides, backs against walls or parts hidden behind other
objects. The room's points are kept where they are visible from at least one of `n` camera positions
inside the room, by open3d's hidden point removal (Katz et al. 2007) from each camera."""
from __future__ import annotations

import numpy as np
import open3d as o3d

CAMERA_HEIGHT = (0.5, 0.75)   # fractions of the wall height a handheld scan is taken from
WALL_CLEARANCE = 0.15         # fraction of each ground side a camera keeps from the walls


def room_cameras(rng: np.random.Generator, length: float, width: float, height: float, n: int) -> np.ndarray:
    """n camera positions (n, 3) inside a room centred at the origin, floor at z = 0."""
    half = np.array([length, width]) * (0.5 - WALL_CLEARANCE)
    xy = rng.uniform(-half, half, size=(n, 2))
    z = rng.uniform(*CAMERA_HEIGHT, size=(n, 1)) * height
    return np.concatenate([xy, z], axis=1)


def visible_points(points: np.ndarray, cameras: np.ndarray) -> np.ndarray:
    """points (N, 3), cameras (C, 3) -> (N,) bool: seen from at least one camera."""
    cloud = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(points.astype(np.float64)))
    radius = 100.0 * float(np.linalg.norm(points.max(0) - points.min(0)))   # open3d's suggested spherical flip radius
    seen = np.zeros(len(points), dtype=bool)
    for camera in cameras:
        _, index = cloud.hidden_point_removal(camera.astype(np.float64).tolist(), radius)
        seen[np.asarray(index, dtype=np.int64)] = True
    return seen
