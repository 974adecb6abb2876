"""Point sets that are not single objects, to check that the verdict rejects them.

Every generator returns an (n, 3) cloud of roughly unit size, like an object in a room.
"""
from __future__ import annotations

import numpy as np

from src.data.object_store import ObjectKey, ObjectStore
from src.data.rooms import generate_room
from src.core.errors import GrabsError

NON_OBJECT_KINDS = ("floor_or_wall", "two_objects", "half_object", "scene_crop")


def _sample(pts: np.ndarray, rng: np.random.Generator, n: int) -> np.ndarray:
    return pts[rng.choice(len(pts), n, replace=len(pts) < n)]


def _room_crop(store: ObjectStore, data_cfg, rng: np.random.Generator, n: int, first_room: int, accept,
               radius=(0.5, 0.5), rooms: int = 5, split: str = "test") -> np.ndarray:
    """A vertical-cylinder crop (radius U(radius)) of a room of `split` whose instance ids satisfy
    `accept(ids (M,)) -> bool`; up to 200 tries per room in rooms first_room, first_room + 1, ..."""
    for r in range(first_room, first_room + rooms):
        room = generate_room(store, data_cfg, split, r)
        for _ in range(200):
            centre = room.points[rng.integers(room.num_points), :2]
            inside = np.linalg.norm(room.points[:, :2] - centre, axis=1) < rng.uniform(*radius)
            if inside.sum() >= 100 and accept(room.instance[inside]):
                return _sample(room.points[inside], rng, n)
    raise GrabsError(f"no room crop of the asked kind in {split} rooms {first_room}..{first_room + rooms - 1}")


def floor_or_wall(store: ObjectStore, data_cfg, rng: np.random.Generator, n: int, index: int,
                  split: str = "test") -> np.ndarray:
    """A cylinder crop (radius 0.3-0.8) of a room holding floor and wall points only."""
    return _room_crop(store, data_cfg, rng, n, 20_000 + index, lambda ids: not ids.any(), radius=(0.3, 0.8), split=split)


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
    return _sample(side, rng, n)


def scene_crop(store: ObjectStore, data_cfg, rng: np.random.Generator, n: int, index: int,
               split: str = "test") -> np.ndarray:
    """A cylinder crop (radius 0.5) of a room where no instance holds 60% of the points."""
    return _room_crop(store, data_cfg, rng, n, 10_000 + index,
                      lambda ids: np.bincount(ids).max() / len(ids) < 0.6, split=split)


def non_object(kind: str, store: ObjectStore, data_cfg, keys: list[ObjectKey], rng: np.random.Generator, n: int,
               index: int, split: str = "test") -> np.ndarray:
    """Set `index` of a non-object kind (one of NON_OBJECT_KINDS) -> (n, 3); rooms of `split`,
    objects from `keys`."""
    if kind == "floor_or_wall":
        return floor_or_wall(store, data_cfg, rng, n, index, split)
    if kind == "two_objects":
        return two_objects(store, keys, rng, n)
    if kind == "half_object":
        return half_object(store, keys, rng, n)
    if kind == "scene_crop":
        return scene_crop(store, data_cfg, rng, n, index, split)
    raise GrabsError(f"unknown non-object kind {kind!r}; valid: {', '.join(NON_OBJECT_KINDS)}")
