"""The segment command as a user runs it: `--help`, start-up before the first scan, and large scans.

  python benchmarks/bench_segment_cli.py [--sizes 100000 1000000 10000000] [--repeats 5]
                                         [--ckpt weights/seg_synthetic.pt] [--out results/bench]

Every number is a wall-clock time of a fresh `python -m src.segment` process (median of `--repeats`
for `--help` and `import torch`, which it is compared with):
- start-up: a run whose only scan is missing (T0: the model is loaded, then the scan is not found);
  one 100k-point scan costs T1 and the same scan twice T2, so the first scan takes T1 - T0 after
  start-up (its one-time costs included) and a further one T2 - T1 (`--no-pictures`: the files the
  network's answer needs; pictures are their own choice);
- large scans: one scan of each size, its time and the process's peak memory (max RSS).
Scans are a synthetic test room (20000 points) made denser: every point becomes `n / 20000` points
jittered by half the room's point spacing, as a finer scan of the same room would sample it. Writes `segment_cli.json` and `.md`.
"""
from __future__ import annotations

import argparse
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from benchmarks.common import machine, write_results  # noqa: E402

TARGETS = {"help_s": 1.0, "startup_over_torch_s": 0.5, "scan_100k_s": 1.0, "scan_1m_s": 8.0, "scan_1m_gb": 4.0}


def run(args: list[str]) -> tuple[float, float, int]:
    """A fresh `python ARGS` in the repository -> (wall seconds, peak RSS GB, exit status)."""
    t0 = time.perf_counter()
    proc = subprocess.Popen([sys.executable, *args], cwd=ROOT, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    _, status, usage = os.wait4(proc.pid, 0)
    seconds = time.perf_counter() - t0
    proc.returncode = os.waitstatus_to_exitcode(status)
    if proc.returncode:
        print(f"  exit {proc.returncode}: {proc.stderr.read().decode().strip().splitlines()[-1:]}", file=sys.stderr)
    return seconds, usage.ru_maxrss / 2 ** 20, proc.returncode   # Linux reports KiB


def dense_scan(path: Path, n_points: int, seed: int = 0) -> None:
    """A synthetic test room (20000 points) with every point replaced by n_points / 20000 copies, jittered."""
    from src.core.config import load_config
    from src.data.object_store import ObjectStore
    from src.data.rooms import generate_room
    from scipy.spatial import cKDTree

    cfg = load_config(["experiment=quick"]).data
    room = generate_room(ObjectStore(cfg, 0), cfg, "test", 50_000)
    copies = int(np.ceil(n_points / room.num_points))
    rng = np.random.default_rng(seed)
    spacing = float(np.median(cKDTree(room.points).query(room.points, 2)[0][:, 1]))
    points = np.repeat(room.points, copies, axis=0)[:n_points]
    points = (points + rng.normal(0.0, spacing / 2, points.shape)).astype(np.float32)   # fills the gaps between samples
    np.savez(path, points=points)


def median_of(args: list[str], repeats: int) -> float:
    return statistics.median(run(args)[0] for _ in range(repeats))


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--sizes", type=int, nargs="+", default=[100_000, 1_000_000, 10_000_000])
    p.add_argument("--repeats", type=int, default=5)
    p.add_argument("--ckpt", default="weights/seg_synthetic.pt")
    p.add_argument("--out", default="results/bench")
    args = p.parse_args()
    result = {"machine": machine(), "ckpt": args.ckpt, "targets": TARGETS,
              "help_s": median_of(["-m", "src.segment", "--help"], args.repeats),
              "import_torch_s": median_of(["-c", "import torch"], args.repeats), "scans": []}
    with tempfile.TemporaryDirectory() as tmp:
        segment = ["-m", "src.segment", "--ckpt", args.ckpt, "--no-pictures", "--no-progress"]
        small = Path(tmp) / "scan_100k.npz"
        dense_scan(small, 100_000)
        twin = Path(tmp) / "scan_100k_twin.npz"
        twin.symlink_to(small)
        missing = Path(tmp) / "missing.npz"          # the model is loaded, then the only scan is not there
        t0 = statistics.median(run([*segment, str(missing), "--out", f"{tmp}/o0"])[0] for _ in range(args.repeats))
        t1 = statistics.median(run([*segment, str(small), "--out", f"{tmp}/o1"])[0] for _ in range(args.repeats))
        t2 = statistics.median(run([*segment, str(small), str(twin), "--out", f"{tmp}/o2"])[0]
                               for _ in range(args.repeats))
        result.update(startup_s=t0, one_scan_s=t1, two_scans_s=t2, scan_100k_s=t1 - t0, next_scan_100k_s=t2 - t1)
        result["startup_over_torch_s"] = result["startup_s"] - result["import_torch_s"]
        for n in args.sizes:
            scan = Path(tmp) / f"scan_{n}.npz"
            dense_scan(scan, n)
            seconds, gb, status = run([*segment, str(scan), "--out", f"{tmp}/big{n}"])
            result["scans"].append({"points": n, "seconds": seconds, "peak_rss_gb": gb, "exit_status": status})
            scan.unlink()
    one_m = next((s for s in result["scans"] if s["points"] == 1_000_000), None)
    if one_m is not None:
        result.update(scan_1m_s=one_m["seconds"], scan_1m_gb=one_m["peak_rss_gb"])
    result["meets"] = {k: bool(result[k] <= v) for k, v in TARGETS.items() if k in result}
    lines = [f"Machine: {result['machine']}; `{args.ckpt}`; fresh processes, medians of {args.repeats}", "",
             "| measure | seconds | target | met |", "|---|---|---|---|"]
    rows = [("`python -m src.segment --help`", "help_s"), ("`import torch` alone", "import_torch_s"),
            ("start-up before the first scan", "startup_s"), ("start-up beyond torch's import", "startup_over_torch_s"),
            ("the first 100k-point scan after start-up", "scan_100k_s"), ("a further 100k-point scan", "next_scan_100k_s")]
    for text, key in rows:
        target = TARGETS.get(key)
        lines.append(f"| {text} | {result[key]:.3f} | {'-' if target is None else f'<= {target:g}'} | "
                     f"{'-' if target is None else ('yes' if result['meets'][key] else 'no')} |")
    lines += ["", "| scan points | seconds (whole process) | peak RSS GB | exit status |", "|---|---|---|---|"]
    lines += [f"| {s['points']:,} | {s['seconds']:.2f} | {s['peak_rss_gb']:.2f} | {s['exit_status']} |" for s in result["scans"]]
    lines += ["", f"Targets: 1 M points <= {TARGETS['scan_1m_s']:g} s and <= {TARGETS['scan_1m_gb']:g} GB (whole process, "
              "start-up included)."]
    write_results(args.out, "segment_cli", result, lines)


if __name__ == "__main__":
    main()
