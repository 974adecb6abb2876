"""S3DIS rooms: `Area_N/<room>/Annotations/<class>_<k>.txt`, lines `x y z r g b`.

Each annotation file is one instance; semantic ids are 1-based in the usual 13-class order
(chair = 9); 'stairs', present in a few rooms, counts as clutter.
"""
from __future__ import annotations

import re
import warnings
from pathlib import Path

import numpy as np

from src.data.scene import Scene
from src.core.errors import GrabsError

S3DIS_CLASSES = ("ceiling", "floor", "wall", "beam", "column", "window", "door", "table", "chair", "sofa",
                 "bookcase", "board", "clutter")
S3DIS_IDS = {name: i + 1 for i, name in enumerate(S3DIS_CLASSES)}
ALIASES = {"stairs": "clutter"}
_FILE = re.compile(r"^(?P<cls>[a-zA-Z]+)_(?P<k>\d+)\.txt$")


def _read_annotation(path: Path) -> np.ndarray:
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", UserWarning)  # "input contained no data": reported below
            data = np.loadtxt(path, dtype=np.float64, ndmin=2)
    except ValueError as exc:
        raise GrabsError(f"{path}: malformed line ({exc})") from None
    if data.size == 0:
        raise GrabsError(f"{path}: no points")
    if data.shape[1] != 6:
        raise GrabsError(f"{path}: expected 6 columns (x y z r g b), got {data.shape[1]}")
    return data


def load_s3dis_room(room_dir: str | Path) -> Scene:
    """One room folder (with Annotations/) -> `Scene` with colours, instance and semantic ids."""
    room_dir = Path(room_dir)
    ann_dir = room_dir / "Annotations"
    if not ann_dir.is_dir():
        raise GrabsError(f"S3DIS room has no Annotations/ folder: {room_dir}")
    files = sorted(ann_dir.glob("*.txt"))
    if not files:
        raise GrabsError(f"{ann_dir}: no annotation files")
    points, colors, instance, semantic = [], [], [], []
    for k, path in enumerate(files, start=1):
        match = _FILE.match(path.name)
        if match is None:
            raise GrabsError(f"{path}: file name is not <class>_<k>.txt")
        cls = ALIASES.get(match["cls"], match["cls"])
        if cls not in S3DIS_IDS:
            raise GrabsError(f"{path}: unknown S3DIS category '{cls}'; valid: {', '.join(S3DIS_CLASSES)}")
        data = _read_annotation(path)
        points.append(data[:, :3])
        colors.append(data[:, 3:] / 255.0)
        instance.append(np.full(len(data), k, np.int32))
        semantic.append(np.full(len(data), S3DIS_IDS[cls], np.int32))
    area = room_dir.parent.name
    return Scene(f"{area}_{room_dir.name}", np.concatenate(points), np.concatenate(instance), np.concatenate(semantic),
                 colors=np.concatenate(colors), class_names={v: k for k, v in S3DIS_IDS.items()},
                 meta={"source": "s3dis", "path": str(room_dir)})


def list_s3dis_rooms(root: str | Path, areas=(1, 2, 3, 4, 5, 6)) -> list[Path]:
    """Room folders of the chosen areas (sorted); a missing area is an error."""
    rooms = []
    for a in areas:
        area = Path(root) / f"Area_{a}"
        if not area.is_dir():
            raise GrabsError(f"S3DIS area not found: {area}")
        rooms += sorted(p for p in area.iterdir() if (p / "Annotations").is_dir())
    return rooms
