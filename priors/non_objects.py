"""Point sets that are not single objects, to check that the verdict rejects them.

Every generator returns an (n, 3) cloud of roughly unit size, like an object in a room.
"""
from __future__ import annotations

import numpy as np

from src.data.object_store import ObjectKey, ObjectStore
from src.data.rooms import generate_room

NON_OBJECT_KINDS = ("floor_or_wall", "two_objects", "half_object", "scene_crop")


def floor_or_wall(rng: np.random.Generator, n: int) -> np.ndarray:
    """A floor patch, alone or meeting a wall (an L-shaped corner)."""
    side = rng.uniform(0.6, 1.0)
    m = n if rng.random() < 0.5 else n // 2
    floor = np.stack([rng.uniform(0, side, m), rng.uniform(0, side, m), np.zeros(m)], 1)
    wall = np.stack([rng.uniform(0, side, n - m), np.zeros(n - m), rng.uniform(0, side, n - m)], 1)
    return np.concatenate([floor, wall]) + rng.normal(scale=0.005, size=(n, 3))


def two_objects(store: ObjectStore, keys: list[ObjectKey], rng: np.random.Generator, n: int) -> np.ndarray:
    """Two objects at 0.6 scale side by side."""
    a, b = (store.samples(keys[int(i)]).surface for i in rng.choice(len(keys), 2, replace=False))
    gap = rng.uniform(0.55, 0.7)
    pts = np.concatenate([0.6 * a[: n // 2], 0.6 * b[: n - n // 2] + [gap, 0.0, 0.0]])
    return pts[rng.permutation(n)]


def half_object(store: ObjectStore, keys: list[ObjectKey], rng: np.random.Generator, n: int) -> np.ndarray:
    """One side of an object cut by a random vertical plane through its centre."""
    surface = store.samples(keys[int(rng.integers(len(keys)))]).surface
    angle = rng.uniform(0, 2 * np.pi)
    side = surface[surface[:, :2] @ np.array([np.cos(angle), np.sin(angle)]) > 0]
    return side[rng.choice(len(side), n, replace=len(side) < n)]


def scene_crop(store: ObjectStore, data_cfg, rng: np.random.Generator, n: int, index: int) -> np.ndarray:
    """A cylinder crop (radius 0.5) of a test room where no instance holds 60% of the points."""
    room = generate_room(store, data_cfg, "test", 10_000 + index)
    for _ in range(200):
        centre = room.points[rng.integers(room.num_points), :2]
        inside = np.linalg.norm(room.points[:, :2] - centre, axis=1) < 0.5
        if inside.sum() < 100:
            continue
        counts = np.bincount(room.instance[inside])
        if counts.max() / inside.sum() < 0.6:
            pts = room.points[inside]
            return pts[rng.choice(len(pts), n, replace=len(pts) < n)]
    pts = room.points[inside]
    return pts[rng.choice(len(pts), n, replace=len(pts) < n)]
