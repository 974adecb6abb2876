"""`python -m src.segment INPUT... --ckpt CKPT --out DIR [--format scannet] [--device cuda]` — segment scans with a
trained model.

INPUT: room `.npz` files, `.ply` point clouds or meshes (vertices xyz, optional rgb; ScanNet
`<scene>_vh_clean_2.ply` included; no labels needed), ScanNet scene folders, S3DIS room folders
(`Area_N/<room>/` with `Annotations/`), or folders of `.npz` / `.ply` files (and ScanNet roots
with `scans/`), expanded to their scenes. CKPT: a segmentation bundle or its run directory.

Per scene, in DIR:
  <scene>.npz  points (N, 3), masks (K, N) bool, scores (K,) best first, instance (N,) (0 = none;
               each point takes its best-scoring mask), label_id
  <scene>.ply  the points coloured by predicted instance (unassigned points grey)
  <scene>.png  the prediction; ground truth | prediction where the input is labelled
  scannet/<scene>.txt + scannet/predicted_masks/  with --format scannet (src/evaluation/scannet_export.py)

Scene ids: a `.npz` file's stem, a `.ply` file's stem without `_vh_clean_2`, a ScanNet folder's
name, `<Area_N>_<room>` for S3DIS. The ScanNet label_id of every prediction is the chair id
(the bundle's `data.segmentation.eval_class_ids[0]`) for a chair-mode bundle, else 1 (class
agnostic). A bad input is reported on one line and skipped; the exit status is 1 if any was.
--device (cpu | cuda | cuda:N, default cpu) is where the network runs; a device this machine lacks
is a one-line error (exit status 2) before anything is read.
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np
import torch
import trimesh
from tqdm import tqdm

from src.core.atomic import atomic_path, save_npz
from src.core.device import CPU, resolve_device, to_device, to_numpy
from src.data.loaders import load_any_scene
from src.data.render import instance_colors, render_comparison, render_scene
from src.data.scene import Scene, load_scene
from src.core.errors import GrabsError, run_cli
from src.core.paths import file_name, output_folder
from src.evaluation.inference_flags import add_inference_arguments, inference_overrides
from src.evaluation.scannet_export import LABEL_MAP, write_scannet_predictions

PLY_SUFFIX = "_vh_clean_2"


def expand_inputs(inputs: list[str]) -> list[Path]:
    """Inputs -> scene sources (files or scene folders); folders of files expand, sorted."""
    out: list[Path] = []
    for item in map(Path, inputs):
        if not item.is_dir() or _is_scene_dir(item):
            out.append(item)  # a missing path is reported when it is loaded
            continue
        children = [d for d in sorted((item / "scans").iterdir()) if _is_scene_dir(d)] if (item / "scans").is_dir() else []
        children += [d for d in sorted(item.iterdir()) if _is_scene_dir(d)]
        children += sorted(p for p in item.iterdir() if p.is_file() and p.suffix in (".npz", ".ply"))
        out += children or [item]  # an empty folder is reported as unusable when loaded
    return out


def _is_scene_dir(path: Path) -> bool:
    return path.is_dir() and ((path / "Annotations").is_dir() or (path / f"{path.name}{PLY_SUFFIX}.ply").is_file())


def read_ply_points(path: Path) -> tuple[np.ndarray, np.ndarray | None]:
    """A PLY point cloud or mesh -> vertices (N, 3) float32, colours (N, 3) in [0, 1] or None."""
    try:
        geom = trimesh.load(path, process=False, file_type="ply")
    except Exception as exc:  # trimesh raises many kinds for a damaged file
        raise GrabsError(f"{path}: malformed PLY ({type(exc).__name__}: {exc})") from None
    points = np.asarray(getattr(geom, "vertices", np.zeros((0, 3))), dtype=np.float32)
    for colors in (getattr(getattr(geom, "visual", None), "vertex_colors", None), getattr(geom, "colors", None)):
        colors = None if colors is None else np.asarray(colors)
        if colors is not None and colors.ndim == 2 and colors.shape[0] == len(points) and colors.shape[1] >= 3:
            return points, colors[:, :3].astype(np.float32) / 255.0
    return points, None


def _unlabelled(scene_id: str, ply: Path) -> Scene:
    points, colors = read_ply_points(ply)
    n = len(points)
    return Scene(scene_id, points, np.zeros(n, np.int32), np.zeros(n, np.int32), colors=colors)


def load_input(path: Path, label_map: str | None = None) -> tuple[str, Scene]:
    """One source -> (scene id, Scene); anything unreadable raises GrabsError."""
    if not path.exists():
        raise GrabsError(f"input not found: {path}")
    if path.is_file() and path.suffix == ".npz":
        return path.stem, load_scene(path, labels_required=False)
    if path.is_file() and path.suffix == ".ply":
        scene_id = path.stem[: -len(PLY_SUFFIX)] if path.stem.endswith(PLY_SUFFIX) else path.stem
        return scene_id, _unlabelled(scene_id, path)
    if path.is_dir() and (path / "Annotations").is_dir():
        scene = load_any_scene(path)
        return scene.scene_id, scene
    if _is_scene_dir(path):  # ScanNet: labelled where its superpoints (and label map) are there
        lmap = label_map or next((str(p / LABEL_MAP) for p in (path.parent, path.parent.parent)
                                  if (p / LABEL_MAP).is_file()), None)
        labelled = (path / f"{path.name}{PLY_SUFFIX}.0.010000.segs.json").is_file() and \
            (lmap is not None or not (path / f"{path.name}.aggregation.json").exists())
        scene = load_any_scene(path, lmap) if labelled else _unlabelled(path.name, path / f"{path.name}{PLY_SUFFIX}.ply")
        return path.name, scene
    raise GrabsError(f"{path}: not a room .npz, a .ply, a ScanNet scene folder, an S3DIS room or a folder of them")


def bundle_label_id(payload: dict) -> int:
    """The ScanNet label_id of the bundle's predictions: its chair id in chair mode, else 1."""
    class_ids = ((payload.get("data_cfg") or {}).get("segmentation") or {}).get("eval_class_ids")
    return int(class_ids[0]) if class_ids else 1


def write_ply(path: Path, points: np.ndarray, instance: np.ndarray) -> None:
    """points (N, 3), predicted instance ids (N,) -> a coloured point-cloud PLY (atomic)."""
    rgb = np.round(instance_colors(instance) * 255).astype(np.uint8)
    cloud = trimesh.PointCloud(points, colors=np.concatenate([rgb, np.full((len(rgb), 1), 255, np.uint8)], 1))
    with atomic_path(path, suffix=".ply") as tmp:
        cloud.export(tmp, file_type="ply")


def write_outputs(out: Path, scene_id: str, scene: Scene, masks: np.ndarray, scores: np.ndarray, label_id: int,
                  scannet: bool, picture: bool = True) -> None:
    """All per-scene files (see the module docstring); masks (K, N) bool, scores (K,)."""
    from src.evaluation.seg import masks_to_instance

    pred = masks_to_instance(masks, scores).astype(np.int32)
    file_name(scene_id, "scene id")                        # it names every output below
    save_npz(out / f"{scene_id}.npz", points=scene.points, masks=masks, scores=scores.astype(np.float32),
             instance=pred, label_id=np.int64(label_id))
    write_ply(out / f"{scene_id}.ply", scene.points, pred)
    if picture:
        if (scene.instance > 0).any():
            render_comparison(scene.points, [("ground truth", scene.instance), ("prediction", pred)],
                              out / f"{scene_id}.png", title=scene_id)
        else:
            render_scene(scene.points, pred, out / f"{scene_id}.png", title=f"{scene_id}: {len(scores)} instances")
    if scannet:
        write_scannet_predictions(out / "scannet", scene_id, masks, scores, label_id)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m src.segment", description="Segment point clouds with a trained model.")
    p.add_argument("inputs", nargs="+", metavar="INPUT", help=".npz rooms, .ply scans, ScanNet/S3DIS scene folders "
                                                              "or folders of them")
    p.add_argument("--ckpt", required=True, help="a segmentation bundle (checkpoints/seg.pt) or its run directory")
    p.add_argument("--out", required=True, help="output folder")
    p.add_argument("--format", choices=("scannet",), default=None, help="also write the ScanNet benchmark layout")
    p.add_argument("--label-map", default=None, help="ScanNet scannetv2-labels.combined.tsv for labelled scene "
                                                     "folders (default: looked up beside them)")
    p.add_argument("--seed", type=int, default=0, help="torch seed set before each scene (default 0)")
    p.add_argument("--device", default=CPU.type, help="where the network runs: cpu | cuda | cuda:N (default cpu)")
    p.add_argument("--no-pictures", action="store_true", help="skip the .png pictures")
    p.add_argument("--no-progress", action="store_true")
    add_inference_arguments(p)
    args = p.parse_args(argv)

    from src.evaluation.seg import load_seg_bundle

    out = output_folder(args.out)
    device = resolve_device(args.device)  # a missing GPU: one line, exit 2, before the bundle is read
    model, payload = load_seg_bundle(args.ckpt, device, inference_overrides(args))
    label_id = bundle_label_id(payload)
    out.mkdir(parents=True, exist_ok=True)
    sources = expand_inputs(args.inputs)
    failed, done = [], {}
    for source in tqdm(sources, desc="segment", unit="scene", disable=args.no_progress):
        try:
            try:
                scene_id, scene = load_input(source, args.label_map)
            except GrabsError:
                raise
            except Exception as exc:  # any unreadable file: skipped, never the end of the batch
                raise GrabsError(f"{source}: unreadable ({type(exc).__name__}: {exc})") from None
            if scene_id in done:
                raise GrabsError(f"scene id {scene_id} already written from {done[scene_id]}")
            torch.manual_seed(args.seed)
            masks, scores = model.segment(to_device(torch.from_numpy(scene.points), device))
            write_outputs(out, scene_id, scene, to_numpy(masks), to_numpy(scores), label_id, args.format == "scannet",
                          picture=not args.no_pictures)
            done[scene_id] = source
        except (GrabsError, OSError, ValueError) as exc:
            failed.append(source)
            msg = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
            tqdm.write(f"error: skipped {msg if str(source) in msg else f'{source}: {msg}'}", file=sys.stderr)
    print(f"segmented {len(done)} of {len(sources)} scene(s) into {out}"
          + (f"; {len(failed)} skipped" if failed else ""))
    return 1 if failed else 0


if __name__ == "__main__":
    run_cli(main)
