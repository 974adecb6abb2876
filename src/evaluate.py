"""`python -m src.evaluate WHAT ...` — evaluation entry points.

  python -m src.evaluate prior runs/quick-vae/checkpoints/prior.pt [--out DIR] [--objects-per-class N]
  python -m src.evaluate seg runs/seg-gt/checkpoints/seg.pt [--split test] [--limit N] [--out DIR]
"""
from __future__ import annotations

import argparse
from pathlib import Path

from src.errors import run_cli


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m src.evaluate", description="Evaluate a trained component.")
    sub = p.add_subparsers(dest="what", required=True)
    prior = sub.add_parser("prior", help="orientation error, reconstructions and the objectness verdict")
    prior.add_argument("checkpoint", help="a prior bundle (checkpoints/prior.pt) or its run directory")
    prior.add_argument("--out", default=None, help="output folder (default: <run>/eval)")
    prior.add_argument("--objects-per-class", type=int, default=None)
    prior.add_argument("--non-objects-per-kind", type=int, default=None)
    prior.add_argument("--cache-dir", default=None, help="object cache (default: the training run's data.cache_dir)")
    prior.add_argument("--no-progress", action="store_true")
    seg = sub.add_parser("seg", help="instance AP of a segmentation checkpoint on a split of its dataset")
    seg.add_argument("checkpoint", help="a segmentation bundle (checkpoints/seg.pt) or its run directory")
    seg.add_argument("--split", default="test")
    seg.add_argument("--limit", type=int, default=None, help="at most this many scenes")
    seg.add_argument("--min-points", type=int, default=100, help="smaller predictions and GT instances are dropped")
    seg.add_argument("--out", default=None, help="output stem (default: <run>/eval/seg_<split>)")
    seg.add_argument("--no-progress", action="store_true")
    args = p.parse_args(argv)
    if args.what == "seg":
        return _evaluate_seg(args)
    from priors.evaluation import evaluate_prior, format_prior_table, load_prior_bundle

    bundle = load_prior_bundle(args.checkpoint)
    out = Path(args.out) if args.out else bundle["path"].parent.parent / "eval"
    summary = evaluate_prior(bundle, out, args.objects_per_class, args.non_objects_per_kind, args.cache_dir,
                             progress=not args.no_progress)
    print(format_prior_table(summary))
    print(f"\nwrote {out / 'prior_eval.json'}, {out / 'prior_eval.md'}")
    return 0


def _evaluate_seg(args) -> int:
    from omegaconf import OmegaConf

    from src.seg_eval import evaluate_model, load_seg_bundle, method_label, write_seg_eval

    model, payload = load_seg_bundle(args.checkpoint)
    data_cfg = OmegaConf.create(payload["data_cfg"])
    out = Path(args.out) if args.out else payload["path"].parent.parent / "eval" / f"seg_{args.split}"
    result = evaluate_model(model, data_cfg, args.split, int(payload["seed"]), args.min_points, args.limit,
                            progress=not args.no_progress, pictures=out.parent / f"pictures_{args.split}")
    json_path, md_path = write_seg_eval(result, out, method_label(payload["targets"]))
    print(md_path.read_text(), end="")
    print(f"\nwrote {json_path}, {md_path}")
    return 0


if __name__ == "__main__":
    run_cli(main)
