"""The stage-1 table: train VAE, AE and diffusion priors and evaluate them on held-out objects.

  python benchmarks/prior_table.py [--experiment quick] [--out results/priors]

f_R is trained once (with the VAE) and shared: the AE run starts from the VAE run's f_R and the
diffusion run from its f_R and f_G (the diffusion prior sits on the VAE), so each network is
trained once. Writes `<out>/<experiment>/prior_table.{md,json}` with training and evaluation times.
"""
from __future__ import annotations

import argparse
import shutil
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from priors.evaluation import evaluate_prior, load_prior_bundle  # noqa: E402
from src.atomic import write_json, write_text  # noqa: E402
from src.config import load_config  # noqa: E402
from src.prior_loop import train_prior  # noqa: E402
from src.run_dir import create_run_dir  # noqa: E402

REUSE = {"vae": (), "ae": ("orientation",), "diffusion": ("orientation", "generative")}


def main(argv=None) -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--experiment", default="quick")
    p.add_argument("--out", default="results/priors")
    p.add_argument("--runs", default="runs")
    p.add_argument("overrides", nargs="*", help="extra config overrides")
    args = p.parse_args(argv)
    rows, timings = {}, {}
    vae_dir = None
    for kind in ("vae", "ae", "diffusion"):
        cfg = load_config([f"prior={kind}", f"experiment={args.experiment}", f"run.root={args.runs}",
                           f"run.name=prior-table-{args.experiment}-{kind}", *args.overrides])
        run_dir = create_run_dir(cfg, "prior")
        for stage in REUSE[kind]:  # start from the VAE run's finished stage checkpoints
            src = vae_dir / "checkpoints" / f"{stage}.pt"
            if not (run_dir / "checkpoints" / f"{stage}.pt").exists():
                shutil.copy2(src, run_dir / "checkpoints" / f"{stage}.pt")
        t0 = time.perf_counter()
        train_prior(cfg, run_dir)
        t_train = time.perf_counter() - t0
        t0 = time.perf_counter()
        summary = evaluate_prior(load_prior_bundle(run_dir), run_dir / "eval", progress=bool(cfg.run.progress))
        timings[kind] = {"train_seconds": t_train, "eval_seconds": time.perf_counter() - t0}
        rows[kind] = summary
        if kind == "vae":
            vae_dir = run_dir
    lines = [f"`python benchmarks/prior_table.py --experiment {args.experiment}`", "",
             "| prior | median yaw err (°) | p90 yaw err (°) | CD full | CD cluttered | objects accepted | non-objects accepted | train (s) |",
             "|---|---|---|---|---|---|---|---|"]
    for kind, s in rows.items():
        pc = s["per_class"].values()
        med = sorted(v["median_yaw_error_deg"] for v in pc)[len(s["per_class"]) // 2]
        p90 = max(v["p90_yaw_error_deg"] for v in pc)
        cdf = sum(v["chamfer_full"] for v in pc) / len(s["per_class"])
        cdc = sum(v["chamfer_cluttered"] for v in pc) / len(s["per_class"])
        lines.append(f"| {kind} | {med:.1f} | {p90:.1f} | {cdf:.3f} | {cdc:.3f} | {100 * s['objects_accept_rate']:.0f}% | "
                     f"{100 * s['non_objects_accept_rate']:.0f}% | {timings[kind]['train_seconds']:.0f} |")
    lines.append("\nYaw: median over classes of the per-class median; p90: worst class. CD: mean over classes.")
    out = Path(args.out) / args.experiment
    write_json(out / "prior_table.json", {"rows": rows, "timings": timings})
    write_text(out / "prior_table.md", "\n".join(lines) + "\n")
    print("\n".join(lines))


if __name__ == "__main__":
    main()
