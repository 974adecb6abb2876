"""`python -m src.data {rooms,objects,show}` — generate synthetic data and look at it.

  python -m src.data rooms --split train --n 4000 --out data/rooms [experiment=quick ...]
  python -m src.data objects --split train --n 20 --out data_cache [--picture objects.png]
  python -m src.data show data/rooms/train/train_00000.npz --out room.png   (or a ScanNet / S3DIS scene;
      room.html beside it is the same scene in 3D, src/data/viewer.py)

Trailing `key=value` tokens are config overrides (see configs/); `--seed` defaults to `seed`.
"""
from __future__ import annotations

import argparse
from pathlib import Path


from src.core.config import load_config
from src.core.errors import GrabsError, run_cli


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="python -m src.data", description=__doc__.splitlines()[0])
    sub = p.add_subparsers(dest="command", required=True)
    rooms = sub.add_parser("rooms", help="generate synthetic rooms as .npz files")
    rooms.add_argument("--split", default="train", choices=["train", "val", "test"])
    rooms.add_argument("--n", type=int, required=True, help="number of rooms")
    rooms.add_argument("--start", type=int, default=0, help="index of the first room")
    rooms.add_argument("--out", required=True, help="output folder (rooms go to OUT/<split>/)")
    objects = sub.add_parser("objects", help="generate and cache object training samples")
    objects.add_argument("--split", default="train", choices=["train", "val", "test"])
    objects.add_argument("--n", type=int, required=True, help="objects per category")
    objects.add_argument("--categories", default=None, help="comma-separated, e.g. chair,sofa (default: data.categories)")
    objects.add_argument("--out", default=None, help="cache folder (default: data.cache_dir)")
    objects.add_argument("--picture", default=None, help="also save a PNG gallery of the objects")
    show = sub.add_parser("show", help="render a scene coloured by instance")
    show.add_argument("room", help="a room .npz, a ScanNet scene folder or _vh_clean_2.ply, or an S3DIS room folder")
    show.add_argument("--label-map", default=None, help="ScanNet scannetv2-labels.combined.tsv (labelled scenes)")
    show.add_argument("--out", required=True, help="PNG file to write (and its 3D view, the .html beside it)")
    for s in (rooms, objects):
        s.add_argument("--seed", type=int, default=None, help="default: the config's seed")
        s.add_argument("overrides", nargs="*", help="config overrides, e.g. experiment=smoke data.rooms.n_points=8000")
    return p


def main(argv: list[str] | None = None) -> int:
    args = _parser().parse_args(argv)
    if args.command == "show":
        from src.data.loaders import load_any_scene
        from src.data.render import render_scene
        from src.data.viewer import write_view

        scene = load_any_scene(args.room, args.label_map)
        out = render_scene(scene.points, scene.instance, args.out, title=scene.scene_id)
        view = write_view(scene.points, [("instances", scene.instance)], out.with_suffix(".html"), title=scene.scene_id)
        print(f"wrote {out} and {view} (3D view)")
        return 0
    cfg = load_config(args.overrides)
    seed = cfg.seed if args.seed is None else args.seed
    if args.n < 0:
        raise GrabsError(f"--n must be >= 0, got {args.n}")
    if args.command == "rooms":
        from src.data.generate import generate_rooms

        paths = generate_rooms(cfg.data, seed, args.split, args.n, args.out, progress=cfg.run.progress, start=args.start)
        print(f"{len(paths)} {args.split} rooms in {Path(args.out) / args.split}")
        return 0
    from src.data.generate import generate_objects
    from src.data.object_store import ObjectStore

    categories = args.categories.split(",") if args.categories else list(cfg.data.categories)
    cache = args.out or cfg.data.cache_dir
    keys = generate_objects(cfg.data, seed, args.split, args.n, categories, cache, progress=cfg.run.progress)
    print(f"{len(keys)} {args.split} objects cached in {cache}")
    if args.picture:
        from src.data.generate import save_object_gallery

        out = save_object_gallery(ObjectStore(cfg.data, seed, cache), keys, args.picture, max_shown=36, seed=seed)
        print(f"wrote {out}")
    return 0


if __name__ == "__main__":
    run_cli(main)
