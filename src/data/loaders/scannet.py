"""ScanNet v2 scenes: `scans/<scene>/<scene>_vh_clean_2.ply` with superpoints and labels.

Per scene: the mesh vertices (xyz, rgb) are the points; `<scene>_vh_clean_2.0.010000.segs.json`
(`segIndices`) gives the superpoints; `<scene>.aggregation.json` (`segGroups`: objectId, label,
segments) gives instances, mapped to NYU40 ids through `scannetv2-labels.combined.tsv`
(raw_category -> nyu40id; chair = 5). Scenes without an aggregation file load unlabelled.
"""
from __future__ import annotations

import csv
import json
from pathlib import Path

import numpy as np

from src.data.scene import Scene
from src.core.errors import GrabsError



def read_label_map(path: str | Path) -> tuple[dict[str, int], dict[int, str]]:
    """`scannetv2-labels.combined.tsv` -> (raw_category -> nyu40id, nyu40id -> nyu40class)."""
    path = Path(path)
    if not path.is_file():
        raise GrabsError(f"ScanNet label map not found: {path}")
    raw_to_id, names = {}, {}
    with open(path, newline="") as fh:
        reader = csv.DictReader(fh, delimiter="\t")
        needed = {"raw_category", "nyu40id"}
        if reader.fieldnames is None or not needed <= set(reader.fieldnames):
            raise GrabsError(f"{path}: expected tab-separated columns {sorted(needed)}, got {reader.fieldnames}")
        for line_no, row in enumerate(reader, start=2):
            try:
                nyu = int(row["nyu40id"])
            except (TypeError, ValueError):
                raise GrabsError(f"{path}:{line_no}: nyu40id {row['nyu40id']!r} is not an integer") from None
            raw_to_id[row["raw_category"]] = nyu
            names[nyu] = row.get("nyu40class") or str(nyu)
    return raw_to_id, names


def _read_json(path: Path, what: str) -> dict:
    if not path.is_file():
        raise GrabsError(f"ScanNet {what} not found: {path}")
    try:
        with open(path) as fh:
            return json.load(fh)
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise GrabsError(f"{path}: malformed JSON ({exc})") from exc


def read_scannet_ply(path: Path) -> tuple[np.ndarray, np.ndarray | None]:
    """Vertices (N, 3) float32 and colours (N, 3) in [0, 1] (or None) of a ScanNet mesh, in file order."""
    import trimesh   # here, not at the top: reading an .npz needs no mesh library

    if not path.is_file():
        raise GrabsError(f"ScanNet mesh not found: {path}")
    try:
        geom = trimesh.load(path, process=False)
    except Exception as exc:
        raise GrabsError(f"{path}: malformed PLY ({type(exc).__name__}: {exc})") from exc
    vertices = np.asarray(getattr(geom, "vertices", np.zeros((0, 3))), dtype=np.float32)
    colors = None
    visual = getattr(geom, "visual", None)
    candidates = []
    if visual is not None and getattr(visual, "kind", None) == "vertex":
        candidates.append(visual.vertex_colors)
    if hasattr(geom, "colors"):
        candidates.append(geom.colors)
    for c in candidates:                    # a colourless file gives an empty array here
        c = np.asarray(c)
        if c.ndim == 2 and c.shape[0] == len(vertices) and c.shape[1] >= 3 and len(vertices):
            colors = c[:, :3].astype(np.float32) / 255.0
            break
    return vertices, colors


def load_scannet_scene(scene_dir: str | Path, label_map: str | Path | None = None) -> Scene:
    """One ScanNet scene folder -> `Scene` (points, colours, superpoints, instance, NYU40 semantic)."""
    scene_dir = Path(scene_dir)
    if not scene_dir.is_dir():
        raise GrabsError(f"ScanNet scene folder not found: {scene_dir}")
    name = scene_dir.name
    points, colors = read_scannet_ply(scene_dir / f"{name}_vh_clean_2.ply")
    segs = _read_json(scene_dir / f"{name}_vh_clean_2.0.010000.segs.json", "superpoint file")
    if "segIndices" not in segs:
        raise GrabsError(f"{scene_dir}: segs.json has no 'segIndices'")
    superpoints = np.asarray(segs["segIndices"], dtype=np.int64)
    if superpoints.shape != (len(points),):
        raise GrabsError(f"{scene_dir}: segIndices has {superpoints.size} entries for {len(points)} vertices")
    instance = np.zeros(len(points), np.int32)
    semantic = np.zeros(len(points), np.int32)
    class_names: dict[int, str] = {}
    agg_path = scene_dir / f"{name}.aggregation.json"
    if agg_path.exists():
        if label_map is None:
            raise GrabsError(f"{scene_dir}: labelled scene but no label map (set data.label_map)")
        raw_to_id, class_names = read_label_map(label_map)
        agg = _read_json(agg_path, "aggregation file")
        if "segGroups" not in agg:
            raise GrabsError(f"{agg_path}: no 'segGroups'")
        seg_to_vertices: dict[int, np.ndarray] = {}
        order = np.argsort(superpoints, kind="stable")
        uniq, starts = np.unique(superpoints[order], return_index=True)
        for s, chunk in zip(uniq, np.split(order, starts[1:])):
            seg_to_vertices[int(s)] = chunk
        for group in agg["segGroups"]:
            try:
                obj_id, label, segments = int(group["objectId"]), str(group["label"]), group["segments"]
            except (KeyError, TypeError, ValueError) as exc:
                raise GrabsError(f"{agg_path}: malformed segGroup ({exc})") from None
            idx = [seg_to_vertices[s] for s in segments if s in seg_to_vertices]
            if idx:
                idx = np.concatenate(idx)
                instance[idx] = obj_id + 1
                semantic[idx] = raw_to_id.get(label, 0)
    return Scene(name, points, instance, semantic, colors=colors, superpoints=superpoints.astype(np.int32),
                 class_names=class_names, meta={"source": "scannet", "path": str(scene_dir)})


def read_scannet_gt_txt(path: str | Path) -> tuple[np.ndarray, np.ndarray]:
    """The benchmark's ground truth `<scene>.txt` (one integer a vertex, semantic id * 1000 + instance id,
    instance id 0 = no instance), as ScanNet's export_train_mesh_for_evaluation writes it -> instance (N,)
    int32 (1, 2, ... per distinct labelled value, 0 = none), NYU40 semantic (N,) int32."""
    path = Path(path)
    try:
        tokens = path.read_bytes().split()
    except OSError as exc:
        raise GrabsError(f"{path}: unreadable ground-truth file ({exc})") from None
    if not tokens:
        raise GrabsError(f"{path}: empty ground-truth file (one integer a vertex expected)")
    values = np.asarray(tokens)
    bad = np.flatnonzero(~np.char.isdigit(values))
    if len(bad):
        raise GrabsError(f"{path}:{bad[0] + 1}: expected a non-negative integer (semantic * 1000 + instance), "
                         f"got {values[bad[0]].decode(errors='replace')!r}")
    ids = values.astype(np.int64)
    labelled = ids % 1000 > 0
    instance = np.zeros(len(ids), np.int32)
    instance[labelled] = np.unique(ids[labelled], return_inverse=True)[1] + 1
    return instance, (ids // 1000).astype(np.int32)


def list_scannet_scenes(root: str | Path) -> list[Path]:
    """Scene folders under `<root>/scans/` (sorted)."""
    scans = Path(root) / "scans"
    if not scans.is_dir():
        raise GrabsError(f"ScanNet root {root} has no scans/ folder")
    return sorted(p for p in scans.iterdir() if p.is_dir())
