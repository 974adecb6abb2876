"""Data-parallel training throughput: 1 process against N processes under torchrun, same host.

  python benchmarks/bench_ddp.py [--experiment quick] [--processes 1 2] [--seg-epochs 3]
                                 [--prior-steps 40] [--cache-dir data_cache] [--out results/bench]

Each configuration is one `torchrun --standalone --nproc-per-node N -m src.train STAGE ...` run in a
fresh temporary run root; the cores are shared out (OMP_NUM_THREADS = cores / N). Reported:
segmentation training on ground-truth masks (scenes per second over the epochs after the first,
from the run's `seg.csv`) and the prior's f_R stage (steps per second from its training seconds),
each with its ratio to 1 process measured in the same invocation. The rooms and objects of the
experiment are generated (or found) in `--cache-dir` before any timing. Writes `ddp.json`, `ddp.md`.
"""
from __future__ import annotations

import argparse
import csv
import os
import re
import subprocess
import sys
import tempfile
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from benchmarks.common import machine, write_results  # noqa: E402


def _torchrun(nproc: int, args: list[str]) -> str:
    env = {**os.environ, "OMP_NUM_THREADS": str(max(1, (os.cpu_count() or 1) // nproc))}
    cmd = [sys.executable, "-m", "torch.distributed.run", "--standalone", "--nproc-per-node", str(nproc),
           "-m", "src.train", *args]
    out = subprocess.run(cmd, capture_output=True, text=True, env=env)
    if out.returncode != 0:
        raise SystemExit(f"{' '.join(cmd)} failed:\n{out.stderr[-2000:]}")
    return out.stdout


def seg_scenes_per_second(nproc: int, base: list[str], root: Path, epochs: int) -> float:
    name = f"seg-{nproc}"
    _torchrun(nproc, ["seg", *base, "seg.targets=gt", f"seg.epochs={epochs}", f"run.root={root}", f"run.name={name}"])
    with open(root / name / "seg.csv", newline="") as fh:
        rows = list(csv.DictReader(fh))
    later = rows[1:] or rows                       # the first epoch warms up
    return sum(float(r["scenes_per_second"]) for r in later) / len(later)


def prior_steps_per_second(nproc: int, base: list[str], root: Path, steps: int) -> float:
    name = f"prior-{nproc}"
    stdout = _torchrun(nproc, ["prior", *base, "prior.stages=[orientation]", f"prior.orientation.iterations={steps}",
                               f"run.root={root}", f"run.name={name}"])
    seconds = float(re.search(r"orientation_seconds: ([0-9.eE+-]+)", stdout).group(1))
    return steps / seconds


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--experiment", default="quick")
    ap.add_argument("--processes", type=int, nargs="+", default=[1, 2])
    ap.add_argument("--seg-epochs", type=int, default=3)
    ap.add_argument("--prior-steps", type=int, default=40)
    ap.add_argument("--cache-dir", default="data_cache")
    ap.add_argument("--out", default="results/bench")
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        root = Path(tmp)
        base = [f"experiment={args.experiment}", f"data.cache_dir={args.cache_dir}", "run.progress=false", "logger=csv"]
        subprocess.run([sys.executable, "-m", "src.train", "data", *base, f"run.root={root}", "run.name=data"],
                       check=True, capture_output=True)
        rows = []
        for n in args.processes:
            rows.append({"processes": n, "seg_scenes_per_second": seg_scenes_per_second(n, base, root, args.seg_epochs),
                         "prior_orientation_steps_per_second": prior_steps_per_second(n, base, root, args.prior_steps)})
    ref = rows[0]
    for r in rows:
        r["seg_ratio"] = r["seg_scenes_per_second"] / ref["seg_scenes_per_second"]
        r["prior_ratio"] = r["prior_orientation_steps_per_second"] / ref["prior_orientation_steps_per_second"]
    lines = [f"Data-parallel training, `experiment={args.experiment}` ({machine()}); ratios against "
             f"{ref['processes']} process(es), same run", "",
             "| processes | seg scenes/s | ratio | prior f_R steps/s | ratio |", "|---|---|---|---|---|"]
    lines += [f"| {r['processes']} | {r['seg_scenes_per_second']:.2f} | {r['seg_ratio']:.2f} | "
              f"{r['prior_orientation_steps_per_second']:.2f} | {r['prior_ratio']:.2f} |" for r in rows]
    write_results(args.out, "ddp", {"experiment": args.experiment, "machine": machine(), "rows": rows}, lines)


if __name__ == "__main__":
    main()
