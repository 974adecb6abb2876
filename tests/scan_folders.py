"""Scan-like folders for the tests, written here from generated rooms: no real scan is ever needed."""
from pathlib import Path

import numpy as np
import trimesh

from src.data.scene import Scene


def write_votenet(folder: Path, scene: Scene, labels: bool = True) -> Path:
    """`<id>_vert.npy` (N, 6: xyz, RGB 0-255) and, with `labels`, `<id>_ins_label.npy` / `<id>_sem_label.npy`."""
    folder.mkdir(parents=True, exist_ok=True)
    rgb = (scene.colors * 255 if scene.colors is not None else np.full((scene.num_points, 3), 128.0))
    np.save(folder / f"{scene.scene_id}_vert.npy", np.concatenate([scene.points, rgb], 1).astype(np.float32))
    if labels:
        np.save(folder / f"{scene.scene_id}_ins_label.npy", scene.instance.astype(np.uint32))
        np.save(folder / f"{scene.scene_id}_sem_label.npy", scene.semantic.astype(np.uint32))
    return folder / f"{scene.scene_id}_vert.npy"


def write_unlabelled_npz(path: Path, scene: Scene) -> Path:
    """A `.npz` holding `points` (and `colors`) only, as a user's own converted scan would."""
    path.parent.mkdir(parents=True, exist_ok=True)
    arrays = {"points": scene.points} | ({"colors": scene.colors} if scene.colors is not None else {})
    np.savez(path, **arrays)
    return path


def write_ply(path: Path, scene: Scene) -> Path:
    """A coloured point-cloud `.ply` (no labels)."""
    path.parent.mkdir(parents=True, exist_ok=True)
    rgb = np.full((scene.num_points, 4), 200, np.uint8)
    trimesh.PointCloud(scene.points, colors=rgb).export(path, file_type="ply")
    return path


def in_metres(scene: Scene, scale: float = 0.8, scene_id: str | None = None) -> Scene:
    """A synthetic room (unit-size objects) at a real scan's size: objects about `scale` m, with colours."""
    rng = np.random.default_rng(0)
    colors = rng.uniform(0, 1, (scene.num_points, 3)).astype(np.float32)
    return Scene(scene_id or scene.scene_id, scene.points * scale, scene.instance, scene.semantic, colors=colors)
