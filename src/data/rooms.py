"""Synthetic rooms (paper appendix "Details of Our Synthetic Dataset").

4-8 objects, each scaled to unit size and rotated about z, placed one by one on a ground plane
of aspect U(0.6, 1.0) without xy bounding-box overlap (at most 1000 attempts per object, else the
room is dropped and drawn again from the next seed), four walls, surfaces sampled by area and
reduced to exactly `n_points` by farthest-point sampling (with `scan_views`, our option, only the points
seen from that many cameras inside the room: src/data/scan_views.py); xyz only. Train rooms use train-split
objects, test rooms test-split objects.
"""
from __future__ import annotations

import hashlib
import json
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from omegaconf import OmegaConf

from src.data.object_store import GENERATOR_VERSION, ObjectKey, ObjectStore, object_seed
from src.data.primitives import rotation_zyx
from src.data.procedural_classes import CATEGORY_IDS
from src.data.scan_views import room_cameras, visible_points
from src.data.scene import Scene
from src.core.errors import GrabsError
from src.core.seeding import make_rng
from src.geometry.point_ops import farthest_point_indices

MAX_ROOM_RETRIES = 100


@dataclass
class PlacedObject:
    key: ObjectKey
    shape: object
    scale: float
    yaw: float
    translation: np.ndarray   # (3,) world position of the canonical origin
    bbox_xy: np.ndarray       # (2, 2) min / max corner in xy

    def to_local(self, points: np.ndarray) -> np.ndarray:
        """World points (M, 3) -> canonical object frame."""
        return (points - self.translation) @ rotation_zyx(self.yaw) / self.scale

    def sdf(self, points: np.ndarray) -> np.ndarray:
        return self.scale * self.shape.sdf(self.to_local(points))


def room_params(data_cfg) -> dict:
    """Everything that determines a room besides its seed (hashed into the cache check)."""
    rooms = OmegaConf.to_container(data_cfg.rooms, resolve=True)
    for option in ("scan_views", "contact"):   # an option off (null) is left out: the hash of a config without the key
        if rooms.get(option) is None:
            rooms.pop(option, None)
    rooms.pop("colours", None)                  # painted when a room is loaded: the geometry is the same
    return {"version": GENERATOR_VERSION, "rooms": rooms,
            "categories": list(data_cfg.categories), "per_class": dict(data_cfg.objects.per_class)}


def params_hash(params: dict, seed: int) -> str:
    return hashlib.sha1(json.dumps({"seed": seed, **params}, sort_keys=True).encode()).hexdigest()[:16]


def _overlaps(box: np.ndarray, others: list[np.ndarray]) -> bool:
    return any((box[0] < o[1]).all() and (o[0] < box[1]).all() for o in others)


def _object_scale(shape, object_size) -> float:
    """The largest side an object gets in the room: `data.rooms.object_size`, or with "metric" (our
    option) its size as built, in metres (procedural classes)."""
    if object_size != "metric":
        return float(object_size)
    if getattr(shape, "extent", None) is None:
        raise GrabsError("data.rooms.object_size=metric needs procedural objects (their size as built); "
                         "these objects carry none")
    return float(shape.extent)


def _free_spot(rng, half: np.ndarray, room_half: np.ndarray, placed: list[PlacedObject], attempts: int):
    """A centre (2,) whose box (half-sides `half`) lies in the room and overlaps no placed box, or None."""
    for _attempt in range(attempts):
        centre = rng.uniform(-room_half + half, room_half - half)
        if not _overlaps(np.stack([centre - half, centre + half]), [p.bbox_xy for p in placed]):
            return centre
    return None


def _beside(rng, shape, scale: float, placed: list[PlacedObject], room_half: np.ndarray):
    """`data.rooms.contact` (our option): a place touching one placed object, facing it (a chair at a
    table, a cabinet beside a desk), as real rooms hold furniture -> (yaw, lo, hi, centre) or None when
    that side has no room."""
    other = placed[int(rng.integers(len(placed)))]
    axis, side = int(rng.integers(2)), float(rng.choice([-1.0, 1.0]))
    toward = np.zeros(2)
    toward[axis] = -side                                   # from the new object to its neighbour
    yaw = math.atan2(toward[0], -toward[1])                # the canonical front (-y) turned toward it
    lo, hi = scale * shape.bounds(rotation_zyx(yaw))
    half = (hi[:2] - lo[:2]) / 2
    centre = np.empty(2)
    centre[axis] = other.bbox_xy[1 if side > 0 else 0][axis] + side * half[axis]
    centre[1 - axis] = rng.uniform(other.bbox_xy[0][1 - axis], other.bbox_xy[1][1 - axis])
    box = np.stack([centre - half, centre + half])
    if (np.abs(centre) + half > room_half).any() or _overlaps(box, [p.bbox_xy for p in placed]):
        return None
    return yaw, lo, hi, centre


def _place_objects(store: ObjectStore, rng: np.random.Generator, split: str, categories, rc,
                   length: float, width: float) -> list[PlacedObject] | None:
    n_objects = int(rng.integers(rc.min_objects, rc.max_objects + 1))
    placed: list[PlacedObject] = []
    margin = 0.02
    for _ in range(n_objects):
        key = ObjectKey(str(categories[int(rng.integers(len(categories)))]), split,
                        int(rng.integers(store.per_class[split])))
        shape = store.shape(key)
        scale, yaw = _object_scale(shape, rc.object_size), float(rng.uniform(-math.pi, math.pi))
        lo, hi = scale * shape.bounds(rotation_zyx(yaw))
        half = (hi[:2] - lo[:2]) / 2
        room_half = np.array([length / 2, width / 2]) - margin
        if (half > room_half).any():
            return None
        beside = _beside(rng, shape, scale, placed, room_half) if rc.get("contact") and placed and rng.random() < rc.contact else None
        if beside is not None:
            yaw, lo, hi, centre = beside
            half = (hi[:2] - lo[:2]) / 2
        else:
            centre = _free_spot(rng, half, room_half, placed, int(rc.max_attempts))
            if centre is None:
                return None
        box = np.stack([centre - half, centre + half])
        translation = np.array([centre[0] - (lo[0] + hi[0]) / 2, centre[1] - (lo[1] + hi[1]) / 2, -lo[2]])
        placed.append(PlacedObject(key, shape, scale, yaw, translation, box))
    return placed


def _background(rng, counts, length, width, height) -> list[np.ndarray]:
    floor = np.stack([rng.uniform(-length / 2, length / 2, counts[0]), rng.uniform(-width / 2, width / 2, counts[0]),
                      np.zeros(counts[0])], axis=1)
    walls = [floor]
    for k, (axis, side) in enumerate([(0, -1), (0, 1), (1, -1), (1, 1)]):
        m = counts[1 + k]
        along = length if axis == 1 else width  # a wall at x = ±L/2 runs along y
        pts = np.zeros((m, 3))
        pts[:, axis] = side * (length if axis == 0 else width) / 2
        pts[:, 1 - axis] = rng.uniform(-along / 2, along / 2, m)
        pts[:, 2] = rng.uniform(0, height, m)
        walls.append(pts)
    return walls


def generate_room(store: ObjectStore, data_cfg, split: str, index: int) -> Scene:
    """Room `index` of `split`, a pure function of (store seed, data config, split, index)."""
    rc, categories = data_cfg.rooms, list(data_cfg.categories)
    for retry in range(MAX_ROOM_RETRIES):
        rng = make_rng(store.seed, "room", split, index, retry)
        length = float(rng.uniform(*rc.ground_long_side))
        width = float(length * rng.uniform(*rc.aspect))
        placed = _place_objects(store, rng, str(rc.object_splits[split]), categories, rc, length, width)
        if placed is not None:
            break
    else:
        raise GrabsError(f"room {split}/{index}: objects did not fit after {MAX_ROOM_RETRIES} rooms; enlarge data.rooms.ground_long_side")
    height = float(rc.wall_height)
    areas = [length * width, width * height, width * height, length * height, length * height]
    areas += [p.scale**2 * p.shape.surface_area() for p in placed]
    n_total = int(math.ceil(rc.oversample * rc.n_points))
    counts = rng.multinomial(n_total, np.array(areas) / sum(areas))
    background = np.concatenate(_background(rng, counts[:5], length, width, height))
    for p in placed:  # drop floor points covered by an object's footprint
        inside = (background[:, :2] >= p.bbox_xy[0]).all(1) & (background[:, :2] <= p.bbox_xy[1]).all(1)
        if inside.any():
            covered = np.zeros(len(background), dtype=bool)
            covered[inside] = p.sdf(background[inside]) < 0.01 * p.scale
            background = background[~covered]
    clouds, inst, sem = [background], [np.zeros(len(background), np.int32)], [np.zeros(len(background), np.int32)]
    for k, (p, m) in enumerate(zip(placed, counts[5:])):
        local, _ = p.shape.sample_surface(max(int(m), 8), rng)
        clouds.append(p.scale * local @ rotation_zyx(p.yaw).T + p.translation)
        inst.append(np.full(len(local), k + 1, np.int32))
        sem.append(np.full(len(local), CATEGORY_IDS[p.key.category], np.int32))
    points, instance, semantic = np.concatenate(clouds), np.concatenate(inst), np.concatenate(sem)
    if rc.get("scan_views"):
        seen = visible_points(points, room_cameras(rng, length, width, height, int(rc.scan_views)))
        points, instance, semantic = points[seen], instance[seen], semantic[seen]
    if len(points) < rc.n_points:
        raise GrabsError(f"room {split}/{index}: only {len(points)} samples for {rc.n_points} points; raise data.rooms.oversample")
    order = rng.permutation(len(points))  # FPS starts at index 0: make that a random point
    keep = order[farthest_point_indices(points[order], rc.n_points)]
    points, instance, semantic = points[keep], instance[keep], semantic[keep]
    objects = [{"instance": k + 1, "category": p.key.category, "category_id": CATEGORY_IDS[p.key.category],
                "split": p.key.split, "index": p.key.index, "object_seed": object_seed(store.seed, p.key),
                "variant": p.shape.variant, "scale": p.scale, "yaw": p.yaw, "translation": p.translation.tolist(),
                "bbox_xy": p.bbox_xy.tolist(), "n_points": int((instance == k + 1).sum())} for k, p in enumerate(placed)]
    meta = {"seed": store.seed, "split": split, "index": index, "retry": retry, "ground": [length, width],
            "wall_height": height, "objects": objects, "params_hash": params_hash(room_params(data_cfg), store.seed)}
    names = {0: "background", **{CATEGORY_IDS[c]: c for c in categories}}
    return Scene(f"{split}_{index:05d}", points.astype(np.float32), instance, semantic, class_names=names, meta=meta)


def synthetic_rooms_dir(data_cfg, seed: int) -> Path:
    """Where generated rooms of this data config live: keyed by their generation parameters."""
    return Path(data_cfg.cache_dir) / "rooms" / params_hash(room_params(data_cfg), int(seed))


def room_path(out_dir: str | Path, split: str, index: int) -> Path:
    return Path(out_dir) / split / f"{split}_{index:05d}.npz"
