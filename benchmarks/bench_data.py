"""Data-generation throughput: objects per second and rooms per second on this machine.

  python benchmarks/bench_data.py [--objects 12] [--rooms 10] [--out results/bench]

Writes `data.json` and `data.md` (the table the README shows). Times are wall clock on a warm
process; each row's count is in the table so the rate can be checked.
"""
from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from benchmarks.common import machine, write_results  # noqa: E402
from src.core.config import load_config  # noqa: E402
from src.data.object_store import ObjectKey, ObjectStore, compute_samples, object_seed  # noqa: E402
from src.data.procedural_classes import CATEGORIES  # noqa: E402
from src.data.rooms import generate_room  # noqa: E402
from src.geometry.point_ops import farthest_point_indices  # noqa: E402
from src.core.seeding import make_rng  # noqa: E402


def time_objects(experiment: str, n_per_class: int) -> dict:
    cfg = load_config([f"experiment={experiment}"]).data
    store = ObjectStore(cfg, 0)
    oc = cfg.objects
    keys = [ObjectKey(c, "train", i) for c in CATEGORIES for i in range(n_per_class)]
    t0 = time.perf_counter()
    shapes = [store.shape(k) for k in keys]
    t_shape = time.perf_counter() - t0
    t0 = time.perf_counter()
    for k, shape in zip(keys, shapes):
        compute_samples(shape, make_rng(object_seed(0, k), "samples"), oc.n_surface, oc.n_near, oc.n_uniform,
                        oc.near_band, oc.uniform_extent, oc.mesh_resolution)
    t_samples = time.perf_counter() - t0
    return {"experiment": experiment, "objects": len(keys), "n_surface": int(oc.n_surface),
            "n_near": int(oc.n_near), "n_uniform": int(oc.n_uniform), "mesh_resolution": int(oc.mesh_resolution),
            "shape_seconds": t_shape, "samples_seconds": t_samples,
            "shapes_per_second": len(keys) / t_shape, "objects_per_second": len(keys) / (t_shape + t_samples)}


def time_rooms(n: int) -> dict:
    import numpy as np

    from src.data import rooms as rooms_module

    cfg = load_config([]).data  # paper rooms: 20000 points, 4-8 objects
    store = ObjectStore(cfg, 0)
    generate_room(store, cfg, "train", 10_000)  # warm-up
    fps_time = [0.0]

    def timed_fps(points, k):  # the farthest-point reduction's share, timed inside the same rooms
        t = time.perf_counter()
        out = farthest_point_indices(points, k)
        fps_time[0] += time.perf_counter() - t
        return out

    rooms_module.farthest_point_indices = timed_fps
    t0 = time.perf_counter()
    rooms = [generate_room(store, cfg, "train", i) for i in range(n)]
    seconds = time.perf_counter() - t0
    rooms_module.farthest_point_indices = farthest_point_indices
    fps = fps_time[0] / n
    return {"rooms": n, "n_points": int(cfg.rooms.n_points), "seconds": seconds, "rooms_per_second": n / seconds,
            "mean_objects": float(np.mean([len(r.meta["objects"]) for r in rooms])), "fps_seconds_per_room": fps,
            "fps_share": fps / (seconds / n)}


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--objects", type=int, default=4, help="objects per class")
    p.add_argument("--rooms", type=int, default=10)
    p.add_argument("--out", default="results/bench")
    args = p.parse_args()
    objects = [time_objects(e, args.objects) for e in ("quick", "paper")]
    rooms = time_rooms(args.rooms)
    result = {"machine": machine(), "objects": objects, "rooms": rooms}
    lines = [f"Machine: {result['machine']}", "",
             "| what | count | sizes | seconds | per second |", "|---|---|---|---|---|"]
    for o in objects:
        sizes = f"{o['n_surface']} surface, {o['n_near']}+{o['n_uniform']} SDF, mesh {o['mesh_resolution']}^3"
        lines.append(f"| objects with samples (`experiment={o['experiment']}`) | {o['objects']} | {sizes} | "
                     f"{o['shape_seconds'] + o['samples_seconds']:.1f} | {o['objects_per_second']:.2f} |")
    o = objects[0]
    lines.append(f"| object shapes only (primitives) | {o['objects']} | - | {o['shape_seconds']:.2f} | {o['shapes_per_second']:.0f} |")
    lines.append(f"| rooms (paper settings) | {rooms['rooms']} | {rooms['n_points']} points, {rooms['mean_objects']:.1f} objects avg | "
                 f"{rooms['seconds']:.1f} | {rooms['rooms_per_second']:.2f} |")
    lines.append("")
    lines.append(f"Farthest-point reduction is {100 * rooms['fps_share']:.0f}% of a room's time "
                 f"({rooms['fps_seconds_per_room']:.2f} s per room).")
    write_results(args.out, "data", result, lines)


if __name__ == "__main__":
    main()
