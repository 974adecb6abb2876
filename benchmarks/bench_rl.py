"""Does the trained agent beat random containers? One script, same rooms, same budget.

  python benchmarks/bench_rl.py [config overrides...] [--iterations N] [--eval-scenes E]
                                [--name NAME] [--out results/rl]

For `policy=transformer` (or the `--policy` given) and `policy=random`: `python -m src.train rl`
for N iterations (training scenes, the same ones in the same order for both, one rollout of
`rl.max_steps` steps each), then an evaluation rollout on the first E validation rooms with
actions sampled as in training. Reported per policy: success rate (episodes ending on a positive
verdict) in training (last quarter of the iterations) and in evaluation; precision of the
buffer's merged masks against ground truth at IoU 0.5 (a diagnostic, never used for training);
the evaluation masks' precision; wall time. Ratios are trained / random. Writes
`<out>/<name>.json` and `.md`. The config's `device` and `amp` place the networks (the env stays
on the CPU); both are recorded with the timings.

Example (the quick prior): python benchmarks/bench_rl.py experiment=quick \\
    rl.prior_checkpoint=runs/quick-vae-kl5/checkpoints/prior.pt --iterations 80
"""
from __future__ import annotations

import argparse
import csv
import shutil
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from benchmarks.common import machine, write_results  # noqa: E402
from src.core.config import load_config  # noqa: E402
from src.data.datasets import iter_scenes  # noqa: E402
from src.evaluation.rl import evaluate_policy, store_precision  # noqa: E402
from src.data.datasets import training_scenes  # noqa: E402
from src.rl.trainer import RLTrainer  # noqa: E402
from src.core.seeding import seed_everything  # noqa: E402


def run_policy(overrides: list[str], policy: str, iterations: int, eval_scenes: list, root: Path) -> dict:
    cfg = load_config([*overrides, f"policy={policy}", f"rl.iterations={iterations}", f"run.root={root}",
                       f"run.name={policy}", "logger=csv"])
    seed_everything(int(cfg.seed), bool(cfg.run.deterministic))
    shutil.rmtree(root / policy, ignore_errors=True)
    (root / policy / "checkpoints").mkdir(parents=True)
    trainer = RLTrainer(cfg, root / policy)
    t0 = time.time()
    trainer.train()
    train_seconds = time.time() - t0
    rows = list(csv.DictReader(open(root / policy / "rl.csv")))
    tail = rows[-max(1, len(rows) // 4):]
    train_scenes = {s.scene_id: s.instance for s in (f() for f in training_scenes(cfg))}
    masks, matched, background = store_precision(trainer.buffer.reader(), train_scenes)
    t1 = time.time()
    ev = evaluate_policy(cfg, trainer.actor, trainer.encoder, trainer.service, eval_scenes, seed=int(cfg.seed) + 1)
    out = {"policy": policy, "device": str(trainer.device), "amp": trainer.amp, "iterations": iterations, "train_seconds": train_seconds, "eval_seconds": time.time() - t1,
           "train_success_rate_last_quarter": float(np.mean([float(r["success_rate"]) for r in tail])),
           "train_success_rate_first_quarter": float(np.mean([float(r["success_rate"]) for r in rows[:len(tail)]])),
           "buffer_masks": masks, "buffer_masks_matching_gt": matched,
           "buffer_precision": matched / masks if masks else 0.0,
           "buffer_background_fraction": background / masks if masks else 0.0, **{f"eval_{k}": v for k, v in ev.items()}}
    trainer.buffer.close()
    return out


def ratio(a: float, b: float) -> float:
    return a / b if b > 0 else (float("inf") if a > 0 else float("nan"))


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("overrides", nargs="*")
    p.add_argument("--policy", default="transformer")
    p.add_argument("--iterations", type=int, default=80)
    p.add_argument("--eval-scenes", type=int, default=20)
    p.add_argument("--name", default="rl")
    p.add_argument("--out", default="results/rl")
    p.add_argument("--runs", default="runs/bench-rl", help="run directories of the two trainings")
    args = p.parse_intermixed_args()  # options may sit between the overrides
    cfg = load_config(args.overrides)
    eval_scenes = list(iter_scenes(cfg.data, "val", int(cfg.seed), limit=args.eval_scenes))
    root = Path(args.runs) / args.name
    res = {name: run_policy(args.overrides, name, args.iterations, eval_scenes, root) for name in (args.policy, "random")}
    t, r = res[args.policy], res["random"]
    keys = [("train_success_rate_first_quarter", "success rate, training, first quarter"),
            ("train_success_rate_last_quarter", "success rate, training, last quarter"),
            ("eval_success_rate", f"success rate, evaluation ({len(eval_scenes)} val rooms)"),
            ("buffer_masks", "buffer masks (merged)"), ("buffer_precision", "buffer-mask precision (IoU 0.5 vs GT)"),
            ("buffer_background_fraction", "buffer masks of floor/wall only (>= 95% of points)"),
            ("eval_masks", "evaluation masks (merged per room)"), ("eval_mask_precision", "evaluation-mask precision"),
            ("train_seconds", "RL wall time (s)")]
    ratios = {k: ratio(float(t[k]), float(r[k])) for k, _ in keys}
    lines = [f"# Trained `{args.policy}` vs `random` containers — {args.iterations} training rooms each",
             "", f"`python benchmarks/bench_rl.py {' '.join(args.overrides)} --iterations {args.iterations} "
             f"--eval-scenes {args.eval_scenes} --name {args.name}` on {machine()}, device {t['device']}, amp {t['amp']}", "",
             f"| | {args.policy} | random | ratio |", "|---|---|---|---|"]
    for k, label in keys:
        fmt = (lambda v: f"{v:.3f}") if isinstance(t[k], float) else str
        lines.append(f"| {label} | {fmt(t[k])} | {fmt(r[k])} | {ratios[k]:.2f} |")
    write_results(args.out, args.name, {"overrides": args.overrides, "machine": machine(), "results": res,
                                        "ratios": ratios}, lines)


if __name__ == "__main__":
    main()
