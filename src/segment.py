"""`python -m src.segment INPUT... [--ckpt CKPT] --out DIR [--format scannet] [--device cuda]` — segment scans
with a trained model (the Python form: `from src import segment, segment_files`, src/api.py).

INPUT: any scan `src/data/loaders/scans.py` reads, labelled or not: room `.npz` files, `.ply` point
clouds or meshes, VoteNet `<scene>_vert.npy` scans, ScanNet scene folders, S3DIS room folders, or
folders of them, expanded to their scenes. CKPT: a segmentation bundle or its run directory (default:
the shipped weights/seg_synthetic.pt).

Per scene, in DIR:
  <scene>.npz  points (N, 3), masks (K, N) bool, scores (K,) best first, instance (N,) (0 = none;
               each point takes its best-scoring mask), label_id
  <scene>.ply  the points coloured by predicted instance (unassigned points grey), with per-vertex
               `instance` (as in the .npz) and `score` (its mask's score; 0 for none) properties
  <scene>.png  the prediction; ground truth | prediction where the input is labelled
  <scene>.html the same in 3D (src/data/viewer.py); index.html lists the scenes with their AP if labelled
  scannet/<scene>.txt + scannet/predicted_masks/  with --format scannet (src/evaluation/scannet_export.py)

Scene ids as in `src/data/loaders/scans.py` (a file's stem, a ScanNet folder's name, ...). The ScanNet
label_id of every prediction is --label-id if given (one of the 18 ids ScanNet's evaluator scores), else
the chair id (the bundle's `data.segmentation.eval_class_ids[0]`) for a chair-mode bundle, else 5, chair
(class agnostic: `AGNOSTIC_LABEL_ID`, src/evaluation/scannet_export.py). A bad input is reported on
one line and skipped; the exit status is 1 if any was.
--device (cpu | cuda | cuda:N, default cpu) is where the network runs; a device this machine lacks
is a one-line error (exit status 2) before anything is read.
"""
from __future__ import annotations

import argparse
import sys
import types

from src.core.errors import GrabsError, run_cli
from src.evaluation.inference_flags import add_inference_arguments, inference_overrides
from src.evaluation.label_ids import AGNOSTIC_LABEL_ID, scored_label_id

# Parsing imports neither torch nor the readers (`--help` answers at once); `main` imports them once
# the arguments are read.


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m src.segment", description="Segment point clouds with a trained model.")
    p.add_argument("inputs", nargs="+", metavar="INPUT", help=".npz rooms, .ply scans, VoteNet *_vert.npy scans, ScanNet/S3DIS scene folders "
                                                              "or folders of them")
    p.add_argument("--ckpt", default=None, help="a segmentation bundle (checkpoints/seg.pt) or its run directory "
                                                "(default: the shipped weights/seg_synthetic.pt)")
    p.add_argument("--out", required=True, help="output folder")
    p.add_argument("--format", choices=("scannet",), default=None, help="also write the ScanNet benchmark layout")
    p.add_argument("--label-id", type=int, default=None,
                   help="the label_id of every prediction in the ScanNet layout (default: the bundle's chair id, "
                        f"else {AGNOSTIC_LABEL_ID}, chair, which ScanNet's evaluator scores)")
    p.add_argument("--label-map", default=None, help="ScanNet scannetv2-labels.combined.tsv for labelled scene "
                                                     "folders (default: looked up beside them)")
    p.add_argument("--seed", type=int, default=0, help="torch seed set before each scene (default 0)")
    p.add_argument("--device", default=None, help="where the network runs: cpu | cuda | cuda:N (default cpu)")
    p.add_argument("--no-pictures", action="store_true", help="skip the .png pictures and .html views")
    p.add_argument("--no-progress", action="store_true")
    add_inference_arguments(p)
    args = p.parse_args(argv)

    from tqdm import tqdm

    from src.api import load_model, load_source, run_model
    from src.core.paths import output_folder
    from src.data.loaders.scans import expand_sources
    from src.evaluation.prediction_outputs import bundle_label_id, write_outputs

    out = output_folder(args.out)
    label_id = None if args.label_id is None else scored_label_id(args.label_id)
    model, payload = load_model(args.ckpt, args.device, inference_overrides(args))
    label_id = bundle_label_id(payload) if label_id is None else label_id
    out.mkdir(parents=True, exist_ok=True)
    sources = expand_sources(args.inputs)
    failed, done, rows = [], {}, []
    for source in tqdm(sources, desc="segment", unit="scene", disable=args.no_progress):
        try:
            scene = load_source(source, args.label_map)   # an unreadable file: skipped, never the end of the batch
            scene_id = scene.scene_id
            if scene_id in done:
                raise GrabsError(f"scene id {scene_id} already written from {done[scene_id]}")
            masks, scores = run_model(model, scene, args.seed)
            rows.append(write_outputs(out, scene_id, scene, masks, scores, label_id, args.format == "scannet",
                                      picture=not args.no_pictures))
            done[scene_id] = source
        except (GrabsError, OSError, ValueError) as exc:
            failed.append(source)
            msg = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
            tqdm.write(f"error: skipped {msg if str(source) in msg else f'{source}: {msg}'}", file=sys.stderr)
    if rows and not args.no_pictures:
        from src.data.viewer import write_index

        write_index(out, rows)
    print(f"segmented {len(done)} of {len(sources)} scene(s) into {out}"
          + (f"; {len(failed)} skipped" if failed else ""))
    return 1 if failed else 0


class _CallableModule(types.ModuleType):
    """Python binds a package's submodule to the package attribute of its name, so `from src import
    segment` finds this module once it has been imported; calling it is the API's `segment`."""

    def __call__(self, *args, **kwargs):
        from src.api import segment

        return segment(*args, **kwargs)


sys.modules[__name__].__class__ = _CallableModule

if __name__ == "__main__":
    run_cli(main)
