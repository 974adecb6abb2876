"""Batch generation with on-disk caching: object samples and synthetic rooms."""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np
from tqdm import tqdm

from src.data.object_store import ObjectKey, ObjectStore
from src.data.rooms import generate_room, params_hash, room_params, room_path
from src.data.scene import save_scene


def _room_is_current(path: Path, expected_hash: str) -> bool:
    if not path.exists():
        return False
    try:
        with np.load(path, allow_pickle=False) as z:
            return json.loads(str(z["meta"])).get("params_hash") == expected_hash
    except Exception:  # unreadable: regenerate it
        return False


def generate_rooms(data_cfg, seed: int, split: str, n: int, out_dir: str | Path, progress: bool = True,
                   start: int = 0) -> list[Path]:
    """Write rooms `start .. start+n-1` of `split` under `out_dir/split/`; current files are kept."""
    store = ObjectStore(data_cfg, seed)
    expected = params_hash(room_params(data_cfg), seed)
    paths = []
    for index in tqdm(range(start, start + n), desc=f"rooms/{split}", unit="room", disable=not progress):
        path = room_path(out_dir, split, index)
        if not _room_is_current(path, expected):
            save_scene(generate_room(store, data_cfg, split, index), path)
        paths.append(path)
    return paths


def generate_objects(data_cfg, seed: int, split: str, n: int, categories, cache_dir: str | Path,
                     progress: bool = True) -> list[ObjectKey]:
    """Fill the object cache with the first n objects per category of `split`."""
    store = ObjectStore(data_cfg, seed, cache_dir)
    keys = [ObjectKey(c, split, i) for c in categories for i in range(n)]
    for key in tqdm(keys, desc=f"objects/{split}", unit="obj", disable=not progress):
        store.samples(key)
    return keys


def save_object_gallery(store: ObjectStore, keys: list[ObjectKey], out: str | Path, max_shown: int = 24,
                        n_points: int = 2500, seed: int = 0) -> Path:
    """PNG of up to `max_shown` cached objects spread evenly over `keys` (titled name and variant)."""
    from src.data.render import render_gallery

    rng = np.random.default_rng(seed)
    shown = keys[:: max(1, len(keys) // max_shown)][:max_shown]
    clouds = []
    for key in shown:
        surface = store.samples(key).surface
        clouds.append(surface[rng.choice(len(surface), min(n_points, len(surface)), replace=False)])
    return render_gallery(clouds, [f"{k.name}\n{store.shape(k).variant}" for k in shown], out)
