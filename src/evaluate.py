"""`python -m src.evaluate WHAT ...` — evaluation entry points.

  python -m src.evaluate prior runs/quick-vae/checkpoints/prior.pt [--out DIR] [--objects-per-class N]
  python -m src.evaluate curves runs/quick-vae [runs/other ...] --out curves.png   (prior.validation curves)
  python -m src.evaluate seg runs/seg-gt/checkpoints/seg.pt [--split test] [--limit N] [--out STEM]
  python -m src.evaluate seg --pred DIR --gt DIR [--chair-id ID] [--min-points 100] [--out STEM]
  python -m src.evaluate baseline hdbscan experiment=quick [--split test] [--limit N] [--out STEM]
  python -m src.evaluate baseline efem experiment=quick rl.prior_checkpoint=runs/<prior>/checkpoints/prior.pt
  python -m src.evaluate baseline discovery experiment=quick rl.prior_checkpoint=... --rl-run runs/<rl run>
  python -m src.evaluate buffer runs/pipeline-quick/rl runs/pipeline-quick/random experiment=quick --out STEM

The second `seg` form evaluates a ScanNet-benchmark prediction folder (`<scene>.txt` +
`predicted_masks/`, as `python -m src.segment --format scannet` writes) against the ground-truth
scenes of a folder (room .npz files matched by file stem, ScanNet or S3DIS scene folders, or the
ScanNet benchmark's ground-truth `<scene>.txt` files: one `semantic_id * 1000 + instance_id` a vertex).
Both write `<STEM>.md`, `<STEM>.csv` and `<STEM>.json`.
"""
from __future__ import annotations

import argparse
from pathlib import Path

from src.core.device import CPU
from src.core.errors import GrabsError, run_cli
from src.evaluation.arguments import check_arguments
from src.evaluation.inference_flags import add_inference_arguments, inference_overrides


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m src.evaluate", description="Evaluate a trained component.")
    sub = p.add_subparsers(dest="what", required=True)
    prior = sub.add_parser("prior", help="orientation error, reconstructions and the objectness verdict")
    prior.add_argument("checkpoint", help="a prior bundle (checkpoints/prior.pt) or its run directory")
    prior.add_argument("--out", default=None, help="output folder (default: <run>/eval, or runs/eval/prior_<name> "
                                                   "for a bundle outside a run's checkpoints/)")
    prior.add_argument("--objects-per-class", type=int, default=None)
    prior.add_argument("--non-objects-per-kind", type=int, default=None)
    prior.add_argument("--cache-dir", default=None, help="object cache (default: the training run's data.cache_dir)")
    prior.add_argument("--split", default="test", choices=["val", "test"],
                       help="objects and rooms to judge: choose thresholds on val, report test (default test)")
    prior.add_argument("--scans", default=None,
                       help="a folder of labelled real scans: judge crops of them (objects, parts, pairs, floor or wall) "
                            "instead of the held-out objects (src/evaluation/prior_crops.py)")
    prior.add_argument("--input-scale", default=None,
                       help="with --scans: prior.objectness.input_scale for the verdict (a number or `extent`; "
                            "default the bundle's)")
    prior.add_argument("--crops-per-kind", type=int, default=40, help="with --scans: crops judged per kind")
    prior.add_argument("--no-progress", action="store_true")
    prior.add_argument("--device", default=CPU.type, help="where the prior's networks run: cpu | cuda | cuda:N")
    seg = sub.add_parser("seg", help="instance AP of a segmentation checkpoint on a split of its dataset, "
                                     "or of a ScanNet-format prediction folder (--pred, --gt)")
    seg.add_argument("checkpoint", nargs="?", default=None,
                     help="a segmentation bundle (checkpoints/seg.pt) or its run directory")
    seg.add_argument("--pred", default=None, help="ScanNet-format prediction folder (<scene>.txt, predicted_masks/)")
    seg.add_argument("--gt", default=None, help="ground-truth scenes: room .npz files (id = file stem), "
                                                "ScanNet scene folders, S3DIS room folders, or the ScanNet "
                                                "benchmark's <scene>.txt files (semantic*1000+instance a vertex)")
    seg.add_argument("--chair-id", type=int, default=None,
                     help="chair mode with this semantic id (ScanNet 5, S3DIS 9); default class agnostic")
    seg.add_argument("--classes", default=None,
                     help="with --pred: the GT classes pooled into one class-agnostic class, as comma-separated "
                          "semantic ids or `scannet18` (the ScanNet benchmark's 18 instance classes; others void); "
                          "default every labelled instance")
    seg.add_argument("--match-labels", action="store_true",
                     help="with --chair-id: count only predictions whose label_id is the chair id")
    seg.add_argument("--label-map", default=None,
                     help="ScanNet scannetv2-labels.combined.tsv (default: looked up in --gt and its parent)")
    seg.add_argument("--method", default=None, help="table row name (default: the prediction folder's name)")
    seg.add_argument("--split", default="test")
    seg.add_argument("--limit", type=int, default=None, help="at most this many scenes")
    seg.add_argument("--min-points", type=int, default=100, help="smaller predictions and GT instances are dropped")
    seg.add_argument("--out", default=None, help="output stem (default: <run>/eval/seg_<split>, "
                                                 "or <pred>/seg_eval with --pred)")
    seg.add_argument("--no-progress", action="store_true")
    seg.add_argument("--device", default=CPU.type, help="where the network runs: cpu | cuda | cuda:N")
    add_inference_arguments(seg)
    base = sub.add_parser("baseline", help="a baseline (hdbscan | efem | discovery) on a split, by the same evaluator")
    base.add_argument("name", help="hdbscan | efem | discovery")
    base.add_argument("overrides", nargs="*", help="config overrides, e.g. experiment=quick rl.prior_checkpoint=...")
    base.add_argument("--rl-run", default=None, help="discovery: the `train rl` run directory of the agent")
    base.add_argument("--split", default="test")
    base.add_argument("--limit", type=int, default=None)
    base.add_argument("--min-points", type=int, default=100)
    base.add_argument("--out", default=None, help="output stem (default: runs/eval/baseline_<name>_<split>)")
    base.add_argument("--no-progress", action="store_true")
    buf = sub.add_parser("buffer", help="what pseudo-mask buffers hold against ground truth: IoU, kinds of error, "
                                        "precision over RL iterations")
    buf.add_argument("runs", nargs="+", help="run directories holding pseudo_masks/ (or the folders), then config "
                                             "overrides (experiment=quick ...) naming their data")
    buf.add_argument("--labels", default=None, help="comma-separated column names (default: run folder names)")
    buf.add_argument("--bins", type=int, default=5, help="bins of RL iterations")
    buf.add_argument("--out", required=True, help="output stem: writes <STEM>.md, .json and .png")
    curves = sub.add_parser("curves", help="verdict AUC and accept rates of prior runs against training time")
    curves.add_argument("runs", nargs="+", help="prior run directories trained with prior.validation.every > 0")
    curves.add_argument("--out", required=True, help="PNG to write (its numbers go beside it as .json)")
    curves.add_argument("--labels", default=None, help="comma-separated legend names (default: run folder names)")
    curves.add_argument("--offset-hours", default=None,
                        help="comma-separated training hours before each run's first row (e.g. the prior it was fine-tuned from)")
    args = p.parse_args(argv)
    check_arguments(args)
    if args.what == "curves":
        from priors.curves import plot_curves

        labels = args.labels.split(",") if args.labels else None
        offsets = [float(x) for x in args.offset_hours.split(",")] if args.offset_hours else None
        print(f"wrote {plot_curves([Path(r) for r in args.runs], Path(args.out), labels, offsets)}")
        return 0
    if args.what == "baseline":
        return _evaluate_baseline(args)
    if args.what == "buffer":
        return _evaluate_buffers(args)
    if args.what == "seg":
        return _evaluate_seg(args)
    from priors.bundle import load_prior_bundle
    from priors.evaluation import evaluate_prior, format_prior_table

    bundle = load_prior_bundle(args.checkpoint, args.device)
    path = bundle["path"]
    if args.scans is not None:
        return _evaluate_prior_on_scans(args, bundle)
    default = path.parent.parent / "eval" if path.parent.name == "checkpoints" else Path("runs") / "eval" / f"prior_{path.stem}"
    out = Path(args.out) if args.out else default if args.split == "test" else default / args.split
    summary = evaluate_prior(bundle, out, args.objects_per_class, args.non_objects_per_kind, args.cache_dir,
                             progress=not args.no_progress, split=args.split)
    print(format_prior_table(summary))
    print(f"\nwrote {out / 'prior_eval.json'}, {out / 'prior_eval.md'}")
    return 0


def _evaluate_prior_on_scans(args, bundle) -> int:
    from src.evaluation.prior_crops import evaluate_prior_on_scans, format_crop_table

    if args.out is None:
        raise GrabsError("evaluate prior --scans needs --out DIR")
    if args.crops_per_kind < 1:
        raise GrabsError(f"--crops-per-kind is {args.crops_per_kind}: expected an integer >= 1")
    scale = args.input_scale
    if scale is not None and scale != "extent":
        try:
            scale = float(scale)
        except ValueError:
            raise GrabsError(f"--input-scale {scale!r}: expected a positive number or `extent`") from None
    summary = evaluate_prior_on_scans(bundle, args.scans, Path(args.out), args.crops_per_kind, scale=scale,
                                      progress=not args.no_progress)
    print(format_crop_table(summary))
    print(f"\nwrote {Path(args.out) / 'prior_scans.json'}")
    return 0


def _evaluate_baseline(args) -> int:
    import torch

    from src.baselines.build import build_baseline
    from src.core.config import load_config
    from src.evaluation.seg import evaluate_predictor, write_seg_eval

    cfg = load_config(args.overrides)
    predict = build_baseline(args.name, cfg, rl_run=args.rl_run)
    out = Path(args.out) if args.out else Path("runs") / "eval" / f"baseline_{args.name}_{args.split}"
    torch.manual_seed(int(cfg.seed))
    result = evaluate_predictor(predict, cfg.data, args.split, int(cfg.seed), args.min_points, args.limit,
                                progress=not args.no_progress, pictures=out.parent / f"pictures_{args.name}",
                                desc=args.name)
    json_path, md_path = write_seg_eval(result, out, args.name)
    print(md_path.read_text(), end="")
    print(f"\nwrote {json_path}, {md_path}, {out.with_suffix('.csv')}")
    return 0


def _evaluate_buffers(args) -> int:
    from src.core.config import load_config
    from src.evaluation.buffer_analysis import analyse_buffer, buffer_instances, write_buffer_analysis

    overrides = [a for a in args.runs if "=" in a]
    roots = [Path(a) for a in args.runs if "=" not in a]
    roots = [r / "pseudo_masks" if (r / "pseudo_masks").is_dir() else r for r in roots]
    labels = args.labels.split(",") if args.labels else [r.parent.name for r in roots]
    if len(labels) != len(roots):
        raise GrabsError(f"--labels names {len(labels)} buffers, {len(roots)} given")
    cfg = load_config(overrides)
    instances = buffer_instances(cfg.data, int(cfg.seed), roots)
    results = {label: analyse_buffer(root, instances, args.bins, int(cfg.rl.masks.min_hits))
               for label, root in zip(labels, roots)}
    paths = write_buffer_analysis(results, Path(args.out), f"Pseudo-mask buffers ({', '.join(labels)})")
    print(Path(paths[1]).read_text(), end="")
    print(f"\nwrote {', '.join(map(str, paths))}")
    return 0


def _evaluate_seg(args) -> int:
    if (args.checkpoint is None) == (args.pred is None and args.gt is None):
        raise GrabsError("evaluate seg needs exactly one of CHECKPOINT or --pred DIR --gt DIR")
    if args.checkpoint is None:
        return _evaluate_pred_folder(args)
    if args.chair_id is not None or args.match_labels or args.label_map or args.method or args.classes:
        raise GrabsError("--chair-id, --classes, --match-labels, --label-map and --method go with --pred/--gt, "
                         "not a checkpoint")
    from omegaconf import OmegaConf

    from segmentation.bundle import load_seg_bundle
    from src.evaluation.seg import evaluate_model, method_label, write_seg_eval

    model, payload = load_seg_bundle(args.checkpoint, args.device, inference_overrides(args))
    data_cfg = OmegaConf.create(payload["data_cfg"])
    out = Path(args.out) if args.out else payload["path"].parent.parent / "eval" / f"seg_{args.split}"
    result = evaluate_model(model, data_cfg, args.split, int(payload["seed"]), args.min_points, args.limit,
                            progress=not args.no_progress, pictures=out.parent / f"pictures_{args.split}")
    json_path, md_path = write_seg_eval(result, out, method_label(payload["targets"]))
    print(md_path.read_text(), end="")
    print(f"\nwrote {json_path}, {md_path}, {out.with_suffix('.csv')}")
    return 0


def _evaluate_pred_folder(args) -> int:
    from src.evaluation.scannet_export import evaluate_prediction_folder, parse_class_ids
    from src.evaluation.seg import write_seg_eval

    if args.pred is None or args.gt is None:
        raise GrabsError("--pred and --gt go together")
    result = evaluate_prediction_folder(args.pred, args.gt, args.chair_id, args.min_points, args.match_labels,
                                        args.label_map, parse_class_ids(args.classes))
    out = Path(args.out) if args.out else Path(args.pred) / "seg_eval"
    json_path, md_path = write_seg_eval(result, out, args.method or Path(args.pred).resolve().name)
    print(md_path.read_text(), end="")
    print(f"\nwrote {json_path}, {md_path}, {out.with_suffix('.csv')}")
    return 0


if __name__ == "__main__":
    run_cli(main)
