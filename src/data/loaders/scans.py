"""Scans in any format we read, labelled or not: what `src.segment`, `evaluate seg --gt` and `data=scans` load.

A source is one of
  <scene>.npz                 a room file (only `points` needed; `colors`, `instance`, `semantic` optional)
  <scene>.ply                 a point cloud or mesh (vertices xyz, optional rgb), e.g. `<scene>_vh_clean_2.ply`
  <scene>_vert.npy            VoteNet's ScanNet preprocessing, with optional `_ins_label.npy` / `_sem_label.npy`
  <scene>/                    a ScanNet scene folder (`<scene>_vh_clean_2.ply`, labelled where its files are)
  <Area_N>/<room>/            an S3DIS room (`Annotations/`)
and a folder of them (ScanNet roots with `scans/` included) expands to its scenes, sorted by id.
Scene ids: a file's stem (without `_vh_clean_2` / `_vert`), a ScanNet folder's name, `<Area_N>_<room>`
for S3DIS. A scan without labels is never an error: it loads with instance and semantic 0.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

from src.core.errors import GrabsError
from src.data.loaders.s3dis import load_s3dis_room
from src.data.loaders.scannet import load_scannet_scene
from src.data.loaders.votenet import VERT_SUFFIX, load_votenet_scene, votenet_scene_id
from src.data.scene import Scene, load_scene

PLY_SUFFIX = "_vh_clean_2"
LABEL_MAP = "scannetv2-labels.combined.tsv"


def is_scene_dir(path: Path) -> bool:
    """A ScanNet scene folder or an S3DIS room folder."""
    return path.is_dir() and ((path / "Annotations").is_dir() or (path / f"{path.name}{PLY_SUFFIX}.ply").is_file())


def is_scan_file(path: Path) -> bool:
    return path.is_file() and (path.suffix in (".npz", ".ply") or path.name.endswith(VERT_SUFFIX))


def scan_id(path: Path) -> str:
    """The scene id of one source (module docstring)."""
    if path.name.endswith(VERT_SUFFIX):
        return votenet_scene_id(path)
    if path.is_dir() and (path / "Annotations").is_dir():
        return f"{path.parent.name}_{path.name}"
    if path.suffix == ".ply" and path.stem.endswith(PLY_SUFFIX):
        return path.stem[: -len(PLY_SUFFIX)]
    return path.stem if path.suffix in (".npz", ".ply") else path.name


def expand_sources(inputs) -> list[Path]:
    """Inputs (files, scene folders, folders of them) -> scene sources in order; folders expand sorted
    by scene id. A missing path stays, to be reported when it is loaded; so does a folder with no scan."""
    out: list[Path] = []
    for item in map(Path, inputs):
        if not item.is_dir() or is_scene_dir(item):
            out.append(item)
            continue
        children = [d for d in (item / "scans").iterdir() if is_scene_dir(d)] if (item / "scans").is_dir() else []
        children += [p for p in item.iterdir() if is_scene_dir(p) or is_scan_file(p)]
        out += sorted(children, key=lambda p: (scan_id(p), str(p))) or [item]
    return out


def scan_sources(folder: str | Path) -> dict[str, Path]:
    """Scene id -> source for every scan in `folder`; a folder with none (or missing) is a one-line error,
    and so are two sources of one id."""
    folder = Path(folder)
    if not folder.is_dir():
        raise GrabsError(f"scan folder not found: {folder}")
    sources: dict[str, Path] = {}
    for path in expand_sources([folder]):
        if path == folder:
            raise GrabsError(f"{folder}: no scans (.npz, .ply, *{VERT_SUFFIX}, ScanNet or S3DIS scene folders)")
        sid = scan_id(path)
        if sid in sources:
            raise GrabsError(f"{folder}: scene id {sid} comes from both {sources[sid].name} and {path.name}")
        sources[sid] = path
    return sources


def read_ply_points(path: Path) -> tuple[np.ndarray, np.ndarray | None]:
    """A PLY point cloud or mesh -> vertices (N, 3) float32, colours (N, 3) in [0, 1] or None."""
    import trimesh   # here, not at the top: reading an .npz needs no mesh library

    try:
        geom = trimesh.load(path, process=False, file_type="ply")
    except Exception as exc:  # trimesh raises many kinds for a damaged file
        raise GrabsError(f"{path}: malformed PLY ({type(exc).__name__}: {exc})") from None
    points = np.asarray(getattr(geom, "vertices", np.zeros((0, 3))), dtype=np.float32)
    for colors in (getattr(getattr(geom, "visual", None), "vertex_colors", None), getattr(geom, "colors", None)):
        colors = None if colors is None else np.asarray(colors)
        if colors is not None and colors.ndim == 2 and colors.shape[0] == len(points) and colors.shape[1] >= 3 \
                and len(points):
            return points, colors[:, :3].astype(np.float32) / 255.0
    return points, None


def unlabelled_ply(scene_id: str, ply: Path) -> Scene:
    points, colors = read_ply_points(ply)
    n = len(points)
    return Scene(scene_id, points, np.zeros(n, np.int32), np.zeros(n, np.int32), colors=colors,
                 meta={"source": "ply", "path": str(ply)})


def load_scan(path: str | Path, label_map: str | Path | None = None) -> Scene:
    """One source -> `Scene` (id as in the module docstring); labels where the source has them."""
    path = Path(path)
    if not path.exists():
        raise GrabsError(f"input not found: {path}")
    sid = scan_id(path)
    if path.is_file() and path.suffix == ".npz":
        scene = load_scene(path, labels_required=False)
        scene.scene_id = sid
        return scene
    if path.is_file() and path.name.endswith(VERT_SUFFIX):
        return load_votenet_scene(path)
    if path.is_file() and path.suffix == ".ply":
        return unlabelled_ply(sid, path)
    if path.is_dir() and (path / "Annotations").is_dir():
        scene = load_s3dis_room(path)
        scene.scene_id = sid
        return scene
    if is_scene_dir(path):  # ScanNet: labelled where its superpoints (and label map) are there
        lmap = label_map or next((str(p / LABEL_MAP) for p in (path.parent, path.parent.parent)
                                  if (p / LABEL_MAP).is_file()), None)
        labelled = (path / f"{path.name}{PLY_SUFFIX}.0.010000.segs.json").is_file() and \
            (lmap is not None or not (path / f"{path.name}.aggregation.json").exists())
        return load_scannet_scene(path, lmap) if labelled else unlabelled_ply(sid, path / f"{path.name}{PLY_SUFFIX}.ply")
    raise GrabsError(f"{path}: not a room .npz, a .ply, a *{VERT_SUFFIX} scan, a ScanNet scene folder, "
                     "an S3DIS room or a folder of them")


def has_labels(scene: Scene) -> bool:
    """Whether the scan carries any instance label (what the evaluation needs)."""
    return bool((scene.instance > 0).any())
