"""RL collection throughput: `rl.collector.workers` = 1 against N worker processes, same host.

  python benchmarks/bench_rl_workers.py [--experiment demo] [--workers 1 2 3 2:shared 2:distributed] [--iterations 12]
                                        [--prior weights/prior_synthetic.pt] [--cache-dir data_cache]
                                        [--out results/bench]

A configuration is a worker count, optionally with `:shared` (`rl.collector.priors=shared`: one
priors service in the trainer, over RPC) and/or `:distributed` (`rl.collector.backend=distributed`).
Each configuration is one `python -m src.train rl ... rl.collector.workers=N` run (PPO included) in
a fresh temporary run root, with the shipped prior's verdicts as the reward. Reported from the
run's `rl.csv`, over the iterations after the first batch (process start-up and first scene loads
are left out): rooms per hour and verdicts per second (every agent's container is judged at every
step: n_agents x max_steps per room), each with its ratio to the first configuration, measured in
the same invocation. The trainer may use every core through torch's threads (PPO runs while the
sync collector's workers wait); each worker takes one thread. Writes `rl_workers.json`, `rl_workers.md`.
"""
from __future__ import annotations

import argparse
import csv
import os
import subprocess
import sys
import tempfile
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from benchmarks.common import machine, write_results  # noqa: E402


OPTIONS = {"shared": "rl.collector.priors=shared", "distributed": "rl.collector.backend=distributed"}


def parse_configuration(spec: str) -> tuple[int, list[str]]:
    """"2:shared" -> (2, ["rl.collector.priors=shared"])."""
    count, *options = spec.split(":")
    unknown = [o for o in options if o not in OPTIONS]
    if unknown or not count.isdigit():
        raise SystemExit(f"--workers {spec}: a worker count with optional :{' :'.join(OPTIONS)}")
    return int(count), [OPTIONS[o] for o in options]


def rooms_per_second(spec: str, base: list[str], root: Path, iterations: int) -> float:
    workers, extra = parse_configuration(spec)
    name = f"rl-{spec.replace(':', '-')}"
    env = {**os.environ, "OMP_NUM_THREADS": str(os.cpu_count() or 1)}   # the workers take one thread each
    cmd = [sys.executable, "-m", "src.train", "rl", *base, f"rl.collector.workers={workers}", *extra,
           f"rl.iterations={iterations}", f"run.root={root}", f"run.name={name}"]
    out = subprocess.run(cmd, capture_output=True, text=True, env=env)
    if out.returncode != 0:
        raise SystemExit(f"{' '.join(cmd)} failed:\n{out.stderr[-2000:]}")
    with open(root / name / "rl.csv", newline="") as fh:
        seconds = [float(r["seconds"]) for r in csv.DictReader(fh)]
    first = workers - 1                          # the last room of the first batch
    return (len(seconds) - 1 - first) / (seconds[-1] - seconds[first])


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--experiment", default="demo")
    ap.add_argument("--workers", nargs="+", default=["1", "2", "3"], help="configurations: N[:shared][:distributed]")
    ap.add_argument("--iterations", type=int, default=12)
    ap.add_argument("--prior", default="weights/prior_synthetic.pt")
    ap.add_argument("--cache-dir", default="data_cache")
    ap.add_argument("--out", default="results/bench")
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        root = Path(tmp)
        base = [f"experiment={args.experiment}", f"data.cache_dir={args.cache_dir}", "run.progress=false",
                "logger=csv", f"rl.prior_checkpoint={args.prior}"]
        subprocess.run([sys.executable, "-m", "src.train", "data", *base, f"run.root={root}", "run.name=data"],
                       check=True, capture_output=True)
        from src.core.config import load_config

        cfg = load_config(base)
        per_room = int(cfg.rl.n_agents) * int(cfg.rl.max_steps)
        rows = [{"workers": n, "rooms_per_second": rooms_per_second(n, base, root, args.iterations)} for n in args.workers]
    ref = rows[0]
    for r in rows:
        r["rooms_per_hour"] = 3600.0 * r["rooms_per_second"]
        r["verdicts_per_second"] = per_room * r["rooms_per_second"]
        r["ratio"] = r["rooms_per_second"] / ref["rooms_per_second"]
    lines = [f"RL collection with PPO, `experiment={args.experiment}` ({machine()}; {per_room} verdicts per room); "
             f"ratios against {ref['workers']} worker(s), same run", "",
             "| workers | rooms/hour | verdicts/s | ratio |", "|---|---|---|---|"]
    lines += [f"| {r['workers']} | {r['rooms_per_hour']:.0f} | {r['verdicts_per_second']:.1f} | {r['ratio']:.2f} |"
              for r in rows]
    write_results(args.out, "rl_workers", {"experiment": args.experiment, "iterations": args.iterations,
                                            "verdicts_per_room": per_room, "machine": machine(), "rows": rows}, lines)


if __name__ == "__main__":
    main()
