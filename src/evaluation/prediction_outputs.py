"""The files `python -m src.segment` writes for one scene (listed in src/segment.py's docstring)."""
from __future__ import annotations

from pathlib import Path

import numpy as np

from src.core.atomic import atomic_path, save_npz
from src.core.paths import file_name
from src.data.palette import instance_colors
from src.data.scene import Scene
from src.evaluation.label_ids import AGNOSTIC_LABEL_ID

PLY_VERTEX = np.dtype([("x", "<f4"), ("y", "<f4"), ("z", "<f4"), ("red", "u1"), ("green", "u1"), ("blue", "u1"),
                       ("alpha", "u1"), ("instance", "<i4"), ("score", "<f4")])
PLY_TYPES = {"f4": "float", "u1": "uchar", "i4": "int"}


def bundle_label_id(payload: dict) -> int:
    """The ScanNet label_id of the bundle's predictions: its chair id in chair mode, else AGNOSTIC_LABEL_ID."""
    class_ids = ((payload.get("data_cfg") or {}).get("segmentation") or {}).get("eval_class_ids")
    return int(class_ids[0]) if class_ids else AGNOSTIC_LABEL_ID


def masks_to_instance(masks: np.ndarray, scores: np.ndarray) -> np.ndarray:
    """masks (K, N) bool, scores (K,) -> instance ids (N,) (0 = none): each point takes the
    best-scoring mask that covers it (for pictures; the metric uses the masks themselves)."""
    ids = np.zeros(masks.shape[1], dtype=np.int64)
    for k in np.argsort(scores):  # ascending, so better masks paint over worse ones
        ids[masks[k]] = k + 1
    return ids


def scene_ap(scene: Scene, masks: np.ndarray, scores: np.ndarray, min_points: int = 100) -> dict:
    """Class-agnostic AP_COLUMNS of one scene's masks (K, N) bool and scores (K,); {} for an unlabelled scene."""
    from src.data.viewer import AP_COLUMNS
    from src.evaluation.metrics import InstanceEvaluator

    if not (scene.instance > 0).any():
        return {}
    evaluator = InstanceEvaluator(min_points=min_points, void_semantic_ids=(0,))
    evaluator.add(masks, scores, scene.instance, scene.semantic)
    result = evaluator.compute()
    return {c: result[c] for c in AP_COLUMNS}


def write_ply(path: Path, points: np.ndarray, instance: np.ndarray, score: np.ndarray) -> None:
    """points (N, 3), predicted instance ids (N,) (0 = none), their masks' scores (N,) -> a binary PLY
    point cloud (atomic) with per-vertex colours, `instance` (int) and `score` (float), for filtering
    by instance in CloudCompare or MeshLab. Written with numpy: the format is a header and one record
    a vertex, and a mesh library's import would be most of the segment command's start-up."""
    rgb = np.round(instance_colors(instance) * 255).astype(np.uint8)
    vertex = np.empty(len(points), dtype=PLY_VERTEX)
    for axis, name in enumerate("xyz"):
        vertex[name] = points[:, axis]
    for channel, name in enumerate(("red", "green", "blue")):
        vertex[name] = rgb[:, channel]
    vertex["alpha"], vertex["instance"], vertex["score"] = 255, instance, score
    header = "".join(["ply\nformat binary_little_endian 1.0\n", f"element vertex {len(points)}\n",
                      *(f"property {PLY_TYPES[PLY_VERTEX[n].str[1:]]} {n}\n" for n in PLY_VERTEX.names), "end_header\n"])
    with atomic_path(path, suffix=".ply") as tmp:
        with open(tmp, "wb") as fh:
            fh.write(header.encode("ascii"))
            fh.write(vertex.tobytes())


def write_outputs(out: Path, scene_id: str, scene: Scene, masks: np.ndarray, scores: np.ndarray, label_id: int,
                  scannet: bool, picture: bool = True) -> dict:
    """All per-scene files (see the module docstring); masks (K, N) bool, scores (K,). Returns the scene's index row."""
    pred = masks_to_instance(masks, scores).astype(np.int32)
    file_name(scene_id, "scene id")                        # it names every output below
    save_npz(out / f"{scene_id}.npz", points=scene.points, masks=masks, scores=scores.astype(np.float32),
             instance=pred, label_id=np.int64(label_id))
    write_ply(out / f"{scene_id}.ply", scene.points, pred, np.concatenate([[0.0], scores])[pred])
    if picture:   # the plotting and viewer libraries are imported only when asked for
        from src.data.render import render_comparison, render_scene
        from src.data.viewer import write_view

        if (scene.instance > 0).any():
            render_comparison(scene.points, [("ground truth", scene.instance), ("prediction", pred)],
                              out / f"{scene_id}.png", title=scene_id)
        else:
            render_scene(scene.points, pred, out / f"{scene_id}.png", title=f"{scene_id}: {len(scores)} instances")
        write_view(scene.points, [("ground truth", scene.instance)] * bool((scene.instance > 0).any())
                   + [("prediction", pred, scores)], out / f"{scene_id}.html", title=scene_id)
    if scannet:
        from src.evaluation.scannet_export import write_scannet_predictions

        write_scannet_predictions(out / "scannet", scene_id, masks, scores, label_id)
    return {"scene": scene_id, "points": scene.num_points, "masks": len(scores),
            **(scene_ap(scene, masks, scores) if picture else {})}
