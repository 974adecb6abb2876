"""Scenes of a split, from whatever the `data` config points at.

  kind=synthetic : generated rooms (cached under data.cache_dir, see src/stages/data.py)
  kind=npz       : <data.root>/<split>/*.npz room files
  kind=scannet   : <data.root>/scans/<scene>/ with data.label_map (default: <root>/scannetv2-labels.combined.tsv);
                   an optional <data.root>/scannetv2_<split>.txt lists the split's scenes
  kind=s3dis     : <data.root>/Area_<N>/<room>/ for N in data.areas
  kind=scans     : every scan in <data.root> (src/data/loaders/scans.py: .npz, .ply, VoteNet *_vert.npy, ScanNet
                   and S3DIS scene folders), labelled or not, for every split: discovery and self-training use
                   the scans' points and colours, and only the test split (the evaluation) keeps their labels
"""
from __future__ import annotations

import uuid
import weakref
from collections.abc import Callable, Iterator, Sequence
from functools import partial
from pathlib import Path

from src.data.loaders import list_s3dis_rooms, list_scannet_scenes, load_s3dis_room, load_scannet_scene
from src.data.loaders.scans import load_scan, scan_sources
from src.data.room_colours import room_colours
from src.data.scene import Scene, load_scene, without_labels
from src.core.errors import GrabsError


def scene_sources(data_cfg, split: str, seed: int = 0) -> list[Path]:
    """The files or folders of the split's scenes, sorted; a wrong root is a one-line error."""
    kind, root = data_cfg.kind, data_cfg.root
    if kind == "synthetic":
        from src.data.rooms import synthetic_rooms_dir

        folder = synthetic_rooms_dir(data_cfg, seed) / split
        if not folder.is_dir():
            raise GrabsError(f"no generated {split} rooms in {folder}; run `python -m src.train data` first")
        return sorted(folder.glob("*.npz"))
    if root is None or not Path(root).is_dir():
        raise GrabsError(f"data.root is {root!r}: set it to your local {kind} copy (data.root=/path/to/{kind})")
    root = Path(root)
    if kind == "npz":
        files = sorted((root / split).glob("*.npz"))
        if not files:
            raise GrabsError(f"no .npz rooms in {root / split}")
        return files
    if kind == "scannet":
        scenes = list_scannet_scenes(root)
        listing = root / f"scannetv2_{split}.txt"
        if listing.exists():
            wanted = set(listing.read_text().split())
            scenes = [s for s in scenes if s.name in wanted]
        return scenes
    if kind == "s3dis":
        return list_s3dis_rooms(root, list(data_cfg.areas))
    if kind == "scans":
        return list(scan_sources(root).values())
    raise GrabsError(f"unknown data.kind '{kind}'; valid: synthetic, npz, scannet, s3dis, scans")


def load_source(data_cfg, source: Path, split: str | None = None) -> Scene:
    """One scene of `scene_sources`; for `kind=scans` the labels stay only on the test split (`split`)."""
    if data_cfg.kind == "scans":
        scene = load_scan(source, data_cfg.get("label_map"))
        return scene if split == "test" else without_labels(scene)
    if data_cfg.kind == "synthetic":
        scene = load_scene(source)
        if data_cfg.rooms.colours is not None:
            scene.colors = room_colours(scene, str(data_cfg.rooms.colours))
        return scene
    if data_cfg.kind == "npz":   # a room without labels is a scan to discover in, not an error
        return load_scene(source, labels_required=False)
    if data_cfg.kind == "scannet":
        label_map = data_cfg.label_map or Path(data_cfg.root) / "scannetv2-labels.combined.tsv"
        return load_scannet_scene(source, label_map)
    return load_s3dis_room(source)


class _Kept:
    """The last scene loaded by the copies of one `SceneSequence` in this process."""

    __slots__ = ("index", "scene", "__weakref__")

    def __init__(self) -> None:
        self.index: int | None = None
        self.scene: Scene | None = None


_KEPT: weakref.WeakValueDictionary[str, _Kept] = weakref.WeakValueDictionary()   # sequence token -> its kept scene


class SceneSequence(Sequence):
    """Scenes by index over `Scene`s or zero-argument loaders (`training_scenes`), the last one loaded
    kept: the env, the policy's `SceneFeed` and the trainer that share one load each visit's scene
    once. Pickled without the scene; the copies of one sequence in a process (a collector worker's
    env and policy) share the scene they keep."""

    def __init__(self, items: Sequence[Scene | Callable[[], Scene]]) -> None:
        self.__setstate__({"items": list(items), "token": uuid.uuid4().hex})

    def __len__(self) -> int:
        return len(self.items)

    def __getitem__(self, index: int) -> Scene:
        kept = self._kept
        if kept.index != index:
            item = self.items[index]
            kept.scene = item() if callable(item) else item
            kept.index = index
        return kept.scene

    def __getstate__(self) -> dict:
        return {"items": self.items, "token": self.token}

    def __setstate__(self, state: dict) -> None:
        self.items, self.token = state["items"], state["token"]
        self._kept = _KEPT.setdefault(self.token, _Kept())


def iter_scenes(data_cfg, split: str, seed: int = 0, limit: int | None = None) -> Iterator[Scene]:
    """Scenes of `split` (at most `limit`, default `data.scenes[split]`)."""
    limit = int(data_cfg.scenes[split]) if limit is None else limit
    for source in scene_sources(data_cfg, split, seed)[:limit]:
        yield load_source(data_cfg, source, split)


def training_scenes(cfg, split: str = "train") -> list:
    """Lazy loaders (zero-argument callables) of the split's scenes, at most data.scenes[split]."""
    sources = scene_sources(cfg.data, split, int(cfg.seed))[: int(cfg.data.scenes[split])]
    if not sources:
        raise GrabsError(f"no {split} scenes for data={cfg.data.name}")
    return [partial(load_source, cfg.data, s, split) for s in sources]
