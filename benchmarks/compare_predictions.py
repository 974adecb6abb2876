"""Are two `python -m src.segment` output folders the same prediction? Per scene: equal masks and
scores, or how far apart (each mask's best IoU with the other folder's, the largest score change).

  python benchmarks/compare_predictions.py BEFORE_DIR AFTER_DIR [--out results/bench]

Used to check that a change to inference keeps every result (docs/benchmarks.md). Writes
`predictions_compared.json` and `.md` to --out.
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from benchmarks.common import machine, write_results  # noqa: E402


def compare(a: Path, b: Path) -> dict:
    """One scene's two .npz predictions -> equality and distance."""
    with np.load(a) as za, np.load(b) as zb:
        ma, mb, sa, sb = za["masks"], zb["masks"], za["scores"], zb["scores"]
    row = {"scene": a.stem, "masks": [len(sa), len(sb)], "identical": bool(ma.shape == mb.shape and (ma == mb).all()
                                                                           and (sa == sb).all())}
    if len(sa) and len(sb):
        inter = ma.astype(np.float32) @ mb.T.astype(np.float32)
        union = ma.sum(1)[:, None] + mb.sum(1)[None, :] - inter
        iou = inter / np.maximum(union, 1)
        row["min_best_iou"] = float(min(iou.max(1).min(), iou.max(0).min()))
        row["max_score_change"] = float(np.abs(sa - sb).max()) if len(sa) == len(sb) else None
    return row


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("before")
    p.add_argument("after")
    p.add_argument("--out", default="results/bench")
    args = p.parse_args()
    before, after = Path(args.before), Path(args.after)
    rows = [compare(f, after / f.name) for f in sorted(before.glob("*.npz")) if (after / f.name).is_file()]
    result = {"machine": machine(), "before": str(before), "after": str(after), "scenes": rows,
              "identical": sum(r["identical"] for r in rows)}
    lines = [f"{result['identical']} of {len(rows)} scenes identical (masks and scores)", "",
             "| scene | masks before, after | identical | lowest best-match IoU | largest score change |",
             "|---|---|---|---|---|"]
    for r in rows:
        lines.append(f"| {r['scene']} | {r['masks'][0]}, {r['masks'][1]} | {'yes' if r['identical'] else 'no'} | "
                     f"{r.get('min_best_iou', float('nan')):.4f} | {r.get('max_score_change') or 0:.2e} |")
    write_results(args.out, "predictions_compared", result, lines)


if __name__ == "__main__":
    main()
