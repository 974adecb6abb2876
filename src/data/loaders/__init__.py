"""Readers of real dataset formats; every scene reader returns `src.data.scene.Scene`.

The readers are imported on first use (`from src.data.loaders import load_scannet_scene` still
works), so reading a room `.npz` loads neither trimesh nor open3d.
"""
from __future__ import annotations

from importlib import import_module
from pathlib import Path
from typing import Any

from src.core.errors import GrabsError

_HOMES = {"SHAPENET_SYNSETS": "shapenet", "ShapeNetObjects": "shapenet", "load_shapenet_mesh": "shapenet",
          "list_s3dis_rooms": "s3dis", "load_s3dis_room": "s3dis",
          "list_scannet_scenes": "scannet", "load_scannet_scene": "scannet"}
__all__ = sorted([*_HOMES, "load_any_scene"])


def __getattr__(name: str) -> Any:
    if name in _HOMES:
        return getattr(import_module(f"src.data.loaders.{_HOMES[name]}"), name)
    raise AttributeError(f"module 'src.data.loaders' has no attribute {name!r}")


def load_any_scene(path: str | Path, label_map: str | Path | None = None):
    """A room `.npz`, a ScanNet scene folder or `_vh_clean_2.ply`, or an S3DIS room folder -> Scene."""
    from src.data.loaders.s3dis import load_s3dis_room
    from src.data.loaders.scannet import load_scannet_scene
    from src.data.scene import load_scene

    path = Path(path)
    if path.suffix == ".npz":
        return load_scene(path)
    if path.suffix == ".ply":
        return load_scannet_scene(path.parent, label_map)
    if path.is_dir() and (path / "Annotations").is_dir():
        return load_s3dis_room(path)
    if path.is_dir() and (path / f"{path.name}_vh_clean_2.ply").exists():
        return load_scannet_scene(path, label_map)
    if not path.exists():
        raise GrabsError(f"input not found: {path}")
    raise GrabsError(f"{path}: not a room .npz, a ScanNet scene or an S3DIS room folder")
