"""Stage-1 step cost: one f_R and one f_G training step at an experiment's sizes, on a device.

  python benchmarks/bench_prior_step.py [--experiment paper] [--device cuda] [--amp off|bf16|fp16]
                                        [--steps 5] [--reference-device cpu] [--out results/bench]

The step is the trainer's own (`PriorTrainer._loss`, backward, clipping, Adam) on batches of the
configured shapes (batch size x encoder points, and x SDF queries for f_G). The batches are drawn
once, at random, from a cloud of the right shape: a step's cost depends on the sizes, not on the
shapes drawn, and so the benchmark needs no object cache. With `--reference-device` the same steps
are also timed there, and the ratio is reported. Writes `prior_step.json` and `prior_step.md`.
"""
from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

import torch  # noqa: E402

from benchmarks.common import machine, write_results  # noqa: E402
from priors.rotation import random_angles, rotate  # noqa: E402
from src.core.config import load_config  # noqa: E402
from src.core.device import CPU, autocast, grad_scaler, precision, resolve_device, scaled_step, to_device  # noqa: E402
from src.stages.prior import PriorTrainer  # noqa: E402


def random_batch(cfg, stage: str, generator: torch.Generator) -> dict:
    """A batch with the shapes of `PriorBatchSampler.batch`: unit-ball clouds, queries and SDF."""
    p = cfg.prior
    b = int(p.orientation.batch_size if stage == "orientation" else p.batch_size)
    n, q = int(p.encoder.n_points), int(p.sdf_loss.n_queries)
    canonical = torch.nn.functional.normalize(torch.randn(b, n, 3, generator=generator), dim=-1) * 0.5
    angles = random_angles(b, generator, float(p.orientation.max_tilt_deg))
    batch = {"observed": rotate(canonical, angles), "canonical": canonical, "angles": angles,
             "is_object": torch.ones(b, n, dtype=torch.bool)}
    if stage == "generative":
        queries = torch.rand(b, q, 3, generator=generator) - 0.5
        batch.update(queries=queries, sdf=queries.norm(dim=-1) - 0.5)
    return batch


def time_steps(cfg, stage: str, device: torch.device, amp: str, steps: int) -> dict:
    """Median seconds of `steps` training steps of `stage` (after one warm-up step)."""
    with tempfile.TemporaryDirectory() as tmp:
        trainer = PriorTrainer(cfg, Path(tmp))
        model = trainer.model_of(stage).train()
        optimiser = torch.optim.Adam(model.parameters(), lr=1e-4)
        scaler = grad_scaler(device, amp)
        generator = torch.Generator().manual_seed(0)
        batch = to_device(random_batch(cfg, stage, generator), device)
        seconds = []
        for step in range(steps + 1):
            t0 = time.perf_counter()
            with autocast(device, amp):
                loss, _ = trainer.recipe(stage).loss(batch, generator)  # .item() inside waits for the device
            optimiser.zero_grad(set_to_none=True)
            scaled_step(loss, optimiser, scaler, model.parameters(), float(cfg.prior.grad_clip))
            float(next(model.parameters()).detach().sum())  # the step's update finished on the device
            if step:
                seconds.append(time.perf_counter() - t0)
        trainer.logger.close()
    return {"step_median_s": float(np.median(seconds)), "steps": steps,
            "parameters": sum(p.numel() for p in model.parameters())}


def main(argv: list[str] | None = None) -> dict:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--experiment", default="paper")
    p.add_argument("--device", default="cuda" if torch.cuda.is_available() else CPU.type)
    p.add_argument("--amp", default="off")
    p.add_argument("--steps", type=int, default=5)
    p.add_argument("--reference-device", default=None, help="also time the steps there (e.g. cpu) for a ratio")
    p.add_argument("--out", default="results/bench")
    args = p.parse_args(argv)
    rows = []
    devices = [args.device] + ([args.reference_device] if args.reference_device else [])
    for name in devices:
        device = resolve_device(name)
        cfg = load_config([f"experiment={args.experiment}", f"device={name}", f"amp={precision(args.amp)}",
                           "logger=csv", "run.progress=false"])
        for stage in ("orientation", "generative"):
            rows.append({"stage": stage, "device": str(device), "amp": precision(args.amp),
                         **time_steps(cfg, stage, device, precision(args.amp), args.steps)})
    result = {"machine": machine(), "experiment": args.experiment, "rows": rows}
    if args.reference_device:
        for stage in ("orientation", "generative"):
            a, b = (r["step_median_s"] for r in rows if r["stage"] == stage)
            result[f"{stage}_speedup_vs_{args.reference_device}"] = b / a
    lines = [f"Machine: {result['machine']}; experiment={args.experiment}", "",
             "| network | device | amp | parameters | s / step |", "|---|---|---|---|---|"]
    lines += [f"| {'f_R' if r['stage'] == 'orientation' else 'f_G'} | {r['device']} | {r['amp']} | {r['parameters']:,} | "
              f"{r['step_median_s']:.4f} |" for r in rows]
    if args.reference_device:
        lines += ["", "Speed-up over " + args.reference_device + ": " + ", ".join(
            f"{'f_R' if s == 'orientation' else 'f_G'} {result[f'{s}_speedup_vs_{args.reference_device}']:.1f}x"
            for s in ("orientation", "generative"))]
    write_results(args.out, "prior_step", result, lines)
    return result


if __name__ == "__main__":
    main()
