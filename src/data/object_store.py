"""Objects by (category, split, index): deterministic seeds, disjoint splits, cached samples.

An object's seed is derived from (base seed, category, split, index), so the train, val and test
pools never share a generator stream. Training samples (surface points with normals,
near-surface and uniform SDF samples, a mesh) are cached as one `.npz` per object, keyed by a hash
of everything that determines them; changing a parameter regenerates, nothing else does.
"""
from __future__ import annotations

import hashlib
import json
import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from src.core.atomic import save_npz
from src.data.part_shape import PartShape
from src.data.procedural_classes import GENERATORS
from src.core.errors import GrabsError
from src.core.seeding import derive_seed, make_rng

SPLITS = ("train", "val", "test")
GENERATOR_VERSION = 1  # bump when procedural_classes changes what a seed produces


@dataclass(frozen=True)
class ObjectKey:
    category: str
    split: str
    index: int

    @property
    def name(self) -> str:
        return f"{self.category}/{self.split}/{self.index:05d}"


@dataclass
class ObjectSamples:
    """Training samples of one canonical object (all float32)."""

    surface: np.ndarray          # (S, 3) surface points
    normals: np.ndarray          # (S, 3) unit outward normals
    near_points: np.ndarray      # (Q, 3) points with |sdf| <= near_band
    near_sdf: np.ndarray         # (Q,)
    uniform_points: np.ndarray   # (U, 3) uniform in [-e, e]^3
    uniform_sdf: np.ndarray      # (U,)
    mesh_vertices: np.ndarray    # (V, 3)
    mesh_faces: np.ndarray       # (F, 3) int32


def check_key(key: ObjectKey, per_class: dict) -> None:
    if key.category not in GENERATORS:
        raise GrabsError(f"unknown category '{key.category}'; valid: {', '.join(GENERATORS)}")
    if key.split not in SPLITS:
        raise GrabsError(f"unknown split '{key.split}'; valid: {', '.join(SPLITS)}")
    if not 0 <= key.index < int(per_class[key.split]):
        raise GrabsError(f"object index {key.index} outside the {key.split} pool of {per_class[key.split]} per class")


def object_seed(base_seed: int, key: ObjectKey) -> int:
    return derive_seed(base_seed, "object", key.category, key.split, key.index)


def make_shape(base_seed: int, key: ObjectKey) -> PartShape:
    """The procedural object for `key` (cheap: primitives only, no sampling)."""
    if key.category not in GENERATORS:
        raise GrabsError(f"unknown category '{key.category}'; valid: {', '.join(GENERATORS)}")
    return GENERATORS[key.category](make_rng(object_seed(base_seed, key)))


def compute_samples(shape: PartShape, rng: np.random.Generator, n_surface: int, n_near: int, n_uniform: int,
                    near_band: float, uniform_extent: float, mesh_resolution: int) -> ObjectSamples:
    """Sample everything stage 1 trains on from one shape."""
    surface, normals = shape.sample_surface(n_surface, rng)
    near, have = [], 0
    while have < n_near:  # Gaussian offsets along the surface, kept where |sdf| <= band
        base, _ = shape.sample_surface(n_near, rng)
        sigma = np.where(rng.random(n_near) < 0.5, 0.01, near_band / 2)[:, None]
        cand = base + rng.normal(size=base.shape) * sigma
        d = shape.sdf(cand)
        keep = np.abs(d) <= near_band
        near.append((cand[keep], d[keep]))
        have += int(keep.sum())
    near_points = np.concatenate([p for p, _ in near])[:n_near]
    near_sdf = np.concatenate([d for _, d in near])[:n_near]
    uniform = rng.uniform(-uniform_extent, uniform_extent, size=(n_uniform, 3))
    mesh = shape.mesh(mesh_resolution)
    f32 = np.float32
    return ObjectSamples(surface.astype(f32), normals.astype(f32), near_points.astype(f32), near_sdf.astype(f32),
                         uniform.astype(f32), shape.sdf(uniform).astype(f32),
                         np.asarray(mesh.vertices, f32), np.asarray(mesh.faces, np.int32))


class ObjectStore:
    """Procedural objects and their cached training samples.

    `data_cfg` is the `data` config section (uses `objects.*`); `cache_dir=None` disables caching.
    """

    def __init__(self, data_cfg, seed: int, cache_dir: str | os.PathLike | None = None):
        self.cfg = data_cfg.objects
        self.seed = int(seed)
        self.per_class = {s: int(self.cfg.per_class[s]) for s in SPLITS}
        self.cache_dir = Path(cache_dir) if cache_dir is not None else None

    def keys(self, split: str, categories) -> list[ObjectKey]:
        return [ObjectKey(c, split, i) for c in categories for i in range(self.per_class[split])]

    def shape(self, key: ObjectKey) -> PartShape:
        check_key(key, self.per_class)
        return make_shape(self.seed, key)

    def _params(self, key: ObjectKey) -> dict:
        c = self.cfg
        return {"version": GENERATOR_VERSION, "seed": object_seed(self.seed, key), "category": key.category,
                "n_surface": int(c.n_surface), "n_near": int(c.n_near), "n_uniform": int(c.n_uniform),
                "near_band": float(c.near_band), "uniform_extent": float(c.uniform_extent),
                "mesh_resolution": int(c.mesh_resolution)}

    def cache_path(self, key: ObjectKey) -> Path | None:
        if self.cache_dir is None:
            return None
        digest = hashlib.sha1(json.dumps(self._params(key), sort_keys=True).encode()).hexdigest()[:12]
        return self.cache_dir / "objects" / key.category / f"{key.split}_{key.index:05d}_{digest}.npz"

    def samples(self, key: ObjectKey) -> ObjectSamples:
        """Cached samples of `key`, generated (and written atomically) on first use."""
        path = self.cache_path(key)
        if path is not None and path.exists():
            try:
                with np.load(path) as z:
                    return ObjectSamples(**{k: z[k] for k in ObjectSamples.__dataclass_fields__})
            except (OSError, ValueError, KeyError):
                path.unlink()  # unreadable cache entry: regenerate below
        p = self._params(key)
        samples = compute_samples(self.shape(key), make_rng(p["seed"], "samples"), p["n_surface"], p["n_near"],
                                  p["n_uniform"], p["near_band"], p["uniform_extent"], p["mesh_resolution"])
        if path is not None:
            save_npz(path, **samples.__dict__)
        return samples
