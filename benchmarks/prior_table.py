"""The stage-1 table: train VAE, AE and diffusion priors and evaluate them on held-out objects.

  python benchmarks/prior_table.py [--experiment quick] [--out results/priors]

f_R is trained once (with the VAE) and shared: the AE run starts from the VAE run's f_R and the
diffusion run from its f_R and f_G (the diffusion prior sits on the VAE), so each network is
trained once. Writes `<out>/<experiment>/prior_table.{md,json}` with training and evaluation times.

Training resumes from each run's checkpoints, and its wall time adds up across interrupted starts
(`<run>/elapsed.json`), so `--kinds ae` and `--kinds diffusion` (once the VAE is trained) can run in
parallel and a final call with every kind only evaluates and writes the table.
"""
from __future__ import annotations

import argparse
import json
import shutil
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from benchmarks.common import machine  # noqa: E402
from priors.bundle import load_prior_bundle  # noqa: E402
from priors.evaluation import evaluate_prior  # noqa: E402
from src.core.atomic import write_json, write_text  # noqa: E402
from src.core.config import load_config  # noqa: E402
from src.stages.pipeline import StageClock  # noqa: E402
from src.stages.prior import train_prior  # noqa: E402
from src.core.run_dir import open_run_dir  # noqa: E402

KINDS = ("vae", "ae", "diffusion")
REUSE = {"vae": (), "ae": ("orientation",), "diffusion": ("orientation", "generative")}


def main(argv=None) -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--experiment", default="quick")
    p.add_argument("--out", default="results/priors")
    p.add_argument("--runs", default="runs")
    p.add_argument("--kinds", default=",".join(KINDS),
                   help="comma-separated subset of vae,ae,diffusion: train only these (no evaluation); "
                        "with all three (the default): train, evaluate, write the table")
    p.add_argument("--reuse-eval", action="store_true",
                   help="take each run's eval/prior_eval.json when it is newer than its bundle instead of evaluating again")
    p.add_argument("overrides", nargs="*", help="extra config overrides")
    args = p.parse_intermixed_args(argv)  # options may sit between the overrides
    args.kinds = [k for k in args.kinds.split(",") if k]
    if not args.kinds or set(args.kinds) - set(KINDS):
        p.error(f"--kinds takes a comma-separated subset of {','.join(KINDS)}, got {','.join(args.kinds) or 'nothing'}")
    rows, timings = {}, {}
    vae_dir = Path(args.runs) / f"prior-table-{args.experiment}-vae"
    for kind in [k for k in KINDS if k in args.kinds]:
        cfg = load_config([f"prior={kind}", f"experiment={args.experiment}", f"run.root={args.runs}",
                           f"run.name=prior-table-{args.experiment}-{kind}", *args.overrides])
        run_dir, lock = open_run_dir(cfg, "prior")
        with lock:                 # one process per run folder while it trains
            for stage in REUSE[kind]:  # start from the VAE run's finished stage checkpoints
                src = vae_dir / "checkpoints" / f"{stage}.pt"
                if not (run_dir / "checkpoints" / f"{stage}.pt").exists():
                    if not src.exists():
                        raise SystemExit(f"prior_table: {kind} starts from the VAE run's {src}, which is missing: "
                                         "run --kinds vae first")
                    shutil.copy2(src, run_dir / "checkpoints" / f"{stage}.pt")
            with StageClock(run_dir / "elapsed.json") as clock:  # whole training time, across resumed starts
                train_prior(cfg, run_dir)
        t_train = clock.seconds()
        if set(args.kinds) != set(KINDS):
            continue  # training only: the table comes from a call with every kind
        t0 = time.perf_counter()
        done = run_dir / "eval" / "prior_eval.json"
        bundle_path = run_dir / "checkpoints" / "prior.pt"
        if args.reuse_eval and done.exists() and done.stat().st_mtime >= bundle_path.stat().st_mtime:
            summary = json.loads(done.read_text())
            eval_seconds = None  # not evaluated in this call
        else:
            summary = evaluate_prior(load_prior_bundle(run_dir), run_dir / "eval", progress=bool(cfg.run.progress))
            eval_seconds = time.perf_counter() - t0
        timings[kind] = {"train_seconds": t_train, "eval_seconds": eval_seconds}
        rows[kind] = summary
    if set(rows) != set(KINDS):
        print(f"prior_table: trained {', '.join(args.kinds)}; run with every kind for the table")
        return
    command = " ".join(["python benchmarks/prior_table.py", f"--experiment {args.experiment}", *args.overrides])
    lines = [f"`{command}` on {machine()}", "",
             "| prior | median yaw err (°) | p90 yaw err (°) | CD full | CD cluttered | objects accepted "
             "| non-objects accepted | Chamfer test alone: objects / non-objects | verdict AUC | train (s) |",
             "|---|---|---|---|---|---|---|---|---|---|"]
    for kind, s in rows.items():
        pc = s["per_class"].values()
        med = s["median_of_class_median_yaw_deg"]
        p90 = max(v["p90_yaw_error_deg"] for v in pc)
        cdf = sum(v["chamfer_full"] for v in pc) / len(s["per_class"])
        cdc = sum(v["chamfer_cluttered"] for v in pc) / len(s["per_class"])
        lines.append(f"| {kind} | {med:.1f} | {p90:.1f} | {cdf:.3f} | {cdc:.3f} | {100 * s['objects_accept_rate']:.0f}% | "
                     f"{100 * s['non_objects_accept_rate']:.0f}% | {100 * s['objects_accept_rate_chamfer_only']:.0f}% / "
                     f"{100 * s['non_objects_accept_rate_chamfer_only']:.0f}% | {s['verdict_auc']:.2f} | {timings[kind]['train_seconds']:.0f} |")
    lines.append("\nYaw: median over classes of the per-class median; p90: worst class. CD: mean over classes. "
                 "Accepted: the configured verdict (with `prior.objectness.latent_check`: the Chamfer test and a "
                 "typical latent); the Chamfer test alone is the paper's. "
                 "Verdict AUC: objects vs non-objects ranked by the reward test's Chamfer (0.5 = chance). "
                 "Train: wall time of all the run's stages (the AE and diffusion runs reuse the VAE's f_R, "
                 "and the diffusion run its f_G, so their times are their own stages only).")
    non_kinds = list(rows["vae"]["non_objects"])
    lines += ["", "| prior | " + " | ".join(non_kinds) + " |", "|---|" + "---|" * len(non_kinds)]
    for kind, s in rows.items():
        lines.append(f"| {kind} | " + " | ".join(f"{100 * s['non_objects'][n]['accept_rate']:.0f}%" for n in non_kinds) + " |")
    lines.append("\nNon-objects accepted, per kind.")
    out = Path(args.out) / args.experiment
    write_json(out / "prior_table.json", {"rows": rows, "timings": timings})
    write_text(out / "prior_table.md", "\n".join(lines) + "\n")
    print("\n".join(lines))


if __name__ == "__main__":
    main()
