"""The files `python -m src.segment` writes for one scene (listed in src/segment.py's docstring)."""
from __future__ import annotations

from pathlib import Path

import numpy as np
import trimesh

from src.core.atomic import atomic_path, save_npz
from src.core.paths import file_name
from src.data.render import instance_colors, render_comparison, render_scene
from src.data.scene import Scene
from src.data.viewer import write_view
from src.evaluation.label_ids import AGNOSTIC_LABEL_ID
from src.evaluation.scannet_export import write_scannet_predictions


def bundle_label_id(payload: dict) -> int:
    """The ScanNet label_id of the bundle's predictions: its chair id in chair mode, else AGNOSTIC_LABEL_ID."""
    class_ids = ((payload.get("data_cfg") or {}).get("segmentation") or {}).get("eval_class_ids")
    return int(class_ids[0]) if class_ids else AGNOSTIC_LABEL_ID


def write_ply(path: Path, points: np.ndarray, instance: np.ndarray, score: np.ndarray) -> None:
    """points (N, 3), predicted instance ids (N,) (0 = none), their masks' scores (N,) -> a binary PLY
    point cloud (atomic) with per-vertex colours, `instance` (int) and `score` (float), for filtering
    by instance in CloudCompare or MeshLab. trimesh writes custom vertex properties only for a mesh,
    so the points go out as a mesh with no faces."""
    rgb = np.round(instance_colors(instance) * 255).astype(np.uint8)
    rgba = np.concatenate([rgb, np.full((len(rgb), 1), 255, np.uint8)], 1)
    cloud = trimesh.Trimesh(vertices=points, vertex_colors=rgba,
                            vertex_attributes={"instance": np.asarray(instance, np.int32),
                                               "score": np.asarray(score, np.float32)}, process=False)
    with atomic_path(path, suffix=".ply") as tmp:
        cloud.export(tmp, file_type="ply")


def write_outputs(out: Path, scene_id: str, scene: Scene, masks: np.ndarray, scores: np.ndarray, label_id: int,
                  scannet: bool, picture: bool = True) -> dict:
    """All per-scene files (see the module docstring); masks (K, N) bool, scores (K,). Returns the scene's index row."""
    from src.evaluation.seg import masks_to_instance, scene_ap

    pred = masks_to_instance(masks, scores).astype(np.int32)
    file_name(scene_id, "scene id")                        # it names every output below
    save_npz(out / f"{scene_id}.npz", points=scene.points, masks=masks, scores=scores.astype(np.float32),
             instance=pred, label_id=np.int64(label_id))
    write_ply(out / f"{scene_id}.ply", scene.points, pred, np.concatenate([[0.0], scores])[pred])
    if picture:
        if (scene.instance > 0).any():
            render_comparison(scene.points, [("ground truth", scene.instance), ("prediction", pred)],
                              out / f"{scene_id}.png", title=scene_id)
        else:
            render_scene(scene.points, pred, out / f"{scene_id}.png", title=f"{scene_id}: {len(scores)} instances")
        write_view(scene.points, [("ground truth", scene.instance)] * bool((scene.instance > 0).any())
                   + [("prediction", pred, scores)], out / f"{scene_id}.html", title=scene_id)
    if scannet:
        write_scannet_predictions(out / "scannet", scene_id, masks, scores, label_id)
    return {"scene": scene_id, "points": scene.num_points, "masks": len(scores),
            **(scene_ap(scene, masks, scores) if picture else {})}
