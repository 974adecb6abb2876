"""ShapeNetCore v2 objects: `<root>/<synset>/<model>/models/model_normalized.obj`.

ShapeNet models are y-up; they are turned to the project's z-up frame by (x, y, z) -> (x, -z, y)
and normalised (bbox centred, largest side 1). Splits are drawn per category from the sorted
model ids with a fixed seed (80 / 10 / 10), so they are disjoint and stable.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np
import trimesh

from src.data.mesh_shape import MeshShape, normalise_mesh
from src.core.errors import GrabsError
from src.core.seeding import make_rng

SHAPENET_SYNSETS = {"chair": "03001627", "sofa": "04256520", "telephone": "04401088", "airplane": "02691156",
                    "rifle": "04090263", "cabinet": "02933112", "table": "04379243"}
Y_UP_TO_Z_UP = np.array([[1, 0, 0, 0], [0, 0, -1, 0], [0, 1, 0, 0], [0, 0, 0, 1]], dtype=float)
SPLIT_FRACTIONS = {"train": 0.8, "val": 0.1, "test": 0.1}


def load_shapenet_mesh(path: str | Path, category: str) -> MeshShape:
    """One model file -> canonical `MeshShape`; unreadable or empty files raise `GrabsError`."""
    path = Path(path)
    if not path.is_file():
        raise GrabsError(f"ShapeNet model not found: {path}")
    try:
        mesh = trimesh.load(path, force="mesh", process=False)
    except Exception as exc:
        raise GrabsError(f"{path}: cannot parse mesh ({type(exc).__name__}: {exc})") from exc
    if not isinstance(mesh, trimesh.Trimesh) or len(mesh.faces) == 0:
        raise GrabsError(f"{path}: the mesh has no faces")
    if not np.isfinite(mesh.vertices).all():
        raise GrabsError(f"{path}: the mesh has NaN or infinite vertices")
    mesh.apply_transform(Y_UP_TO_Z_UP)
    return MeshShape(normalise_mesh(mesh), category, name=path.parent.parent.name)


class ShapeNetObjects:
    """Models of the chosen categories under a local ShapeNetCore v2 copy."""

    def __init__(self, root: str | Path, categories, seed: int = 0):
        self.root = Path(root) if root else None
        if self.root is None or not self.root.is_dir():
            raise GrabsError(f"ShapeNet root not found: {root} (set data.objects.shapenet_root)")
        self.models: dict[str, dict[str, list[Path]]] = {}
        for category in categories:
            if category not in SHAPENET_SYNSETS:
                raise GrabsError(f"unknown ShapeNet category '{category}'; valid: {', '.join(SHAPENET_SYNSETS)}")
            folder = self.root / SHAPENET_SYNSETS[category]
            files = sorted(folder.glob("*/models/model_normalized.obj"))
            if not files:
                raise GrabsError(f"no models under {folder} (expected <model>/models/model_normalized.obj)")
            order = make_rng(seed, "shapenet_split", category).permutation(len(files))
            n_train = int(round(SPLIT_FRACTIONS["train"] * len(files)))
            n_val = int(round(SPLIT_FRACTIONS["val"] * len(files)))
            picked = [files[i] for i in order]
            self.models[category] = {"train": picked[:n_train], "val": picked[n_train:n_train + n_val],
                                     "test": picked[n_train + n_val:]}

    def paths(self, category: str, split: str) -> list[Path]:
        return self.models[category][split]

    def shape(self, category: str, split: str, index: int) -> MeshShape:
        paths = self.paths(category, split)
        if not 0 <= index < len(paths):
            raise GrabsError(f"ShapeNet {category}/{split} has {len(paths)} models; index {index} is out of range")
        return load_shapenet_mesh(paths[index], category)
