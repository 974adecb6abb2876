"""The `data` stage: fill the object cache, generate the synthetic rooms, draw pictures."""
from __future__ import annotations

import time
from pathlib import Path

from omegaconf import DictConfig

from src.core.atomic import write_json
from src.core.paths import scene_file
from src.core.run_dir import check_config, record_config
from src.data.generate import generate_objects, generate_rooms, save_object_gallery
from src.data.object_store import ObjectStore
from src.data.render import render_scene
from src.data.viewer import write_view
from src.data.rooms import synthetic_rooms_dir
from src.data.scene import load_scene
from src.core.errors import GrabsError
from src.core.run_logger import RunLogger


def rooms_dir(cfg: DictConfig) -> Path:
    return synthetic_rooms_dir(cfg.data, int(cfg.seed))


def run_data_stage(cfg: DictConfig, run_dir: Path) -> dict:
    if cfg.data.kind != "synthetic":
        raise GrabsError(f"the data stage generates synthetic data; data.kind is '{cfg.data.kind}' (use data=synthetic)")
    check_config(run_dir, cfg)
    logger = RunLogger.for_run(run_dir, cfg)
    record_config(run_dir, cfg)                           # the stage has started
    seed, progress = int(cfg.seed), bool(cfg.run.progress)
    summary: dict = {"rooms_dir": str(rooms_dir(cfg)), "cache_dir": str(cfg.data.cache_dir)}
    t0 = time.perf_counter()
    keys = generate_objects(cfg.data, seed, "train", int(cfg.data.objects.per_class.train), list(cfg.data.categories),
                            cfg.data.cache_dir, progress=progress)
    summary["objects"] = len(keys)
    summary["objects_seconds"] = time.perf_counter() - t0
    logger.log("data", 0, objects=len(keys), seconds=summary["objects_seconds"])
    for step, split in enumerate(("train", "val", "test"), start=1):
        t0 = time.perf_counter()
        paths = generate_rooms(cfg.data, seed, split, int(cfg.data.scenes[split]), rooms_dir(cfg), progress=progress)
        summary[f"rooms_{split}"] = len(paths)
        summary[f"rooms_{split}_seconds"] = time.perf_counter() - t0
        logger.log("data", step, objects=len(paths), seconds=summary[f"rooms_{split}_seconds"])
    test_rooms = sorted((rooms_dir(cfg) / "test").glob("*.npz"))[:3]
    for path in test_rooms:
        scene = load_scene(path)
        render_scene(scene.points, scene.instance, scene_file(run_dir, scene.scene_id, ".png"), title=scene.scene_id)
        write_view(scene.points, [("instances", scene.instance)], scene_file(run_dir, scene.scene_id, ".html"),
                   title=scene.scene_id)
    save_object_gallery(ObjectStore(cfg.data, seed, cfg.data.cache_dir), keys, run_dir / "objects.png", seed=seed)
    write_json(run_dir / "data_summary.json", summary)
    logger.close()
    return summary
