"""Readers of real dataset formats; every scene reader returns `src.data.scene.Scene`."""
from __future__ import annotations

from pathlib import Path

from src.data.loaders.s3dis import list_s3dis_rooms, load_s3dis_room
from src.data.loaders.scannet import list_scannet_scenes, load_scannet_scene
from src.data.loaders.shapenet import SHAPENET_SYNSETS, ShapeNetObjects, load_shapenet_mesh
from src.data.scene import Scene, load_scene
from src.core.errors import GrabsError

__all__ = ["SHAPENET_SYNSETS", "ShapeNetObjects", "list_s3dis_rooms", "list_scannet_scenes", "load_any_scene",
           "load_s3dis_room", "load_scannet_scene", "load_shapenet_mesh"]


def load_any_scene(path: str | Path, label_map: str | Path | None = None) -> Scene:
    """A room `.npz`, a ScanNet scene folder or `_vh_clean_2.ply`, or an S3DIS room folder."""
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
