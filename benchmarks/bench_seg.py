"""Segmentation-branch cost: inference seconds per 20000-point room, peak memory, training scenes/s.

  python benchmarks/bench_seg.py [--rooms 10] [--train-steps 4] [--experiments paper quick]
                                 [--checkpoint runs/seg-gt/checkpoints/seg.pt] [--out results/bench]
                                 [--device cpu|cuda|cuda:N] [--amp off|bf16|fp16]

For each experiment's seg config (paper sizes = the defaults) it builds the network (or loads
`--checkpoint`, timed as its own row), segments synthetic test rooms built in memory (backbone,
head and post-processing, as `segment()` runs them) and times a few training steps at the
config's batch size, on `--device` (the training forward under `--amp`). Writes `seg.json` and `seg.md`.
"""
from __future__ import annotations

import argparse
import resource
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

import torch  # noqa: E402

from benchmarks.common import machine, write_results  # noqa: E402
from segmentation.augment import augment_points  # noqa: E402
from segmentation.build import build_criterion, build_model  # noqa: E402
from segmentation.model import SegmentationModel  # noqa: E402
from src.core.config import load_config  # noqa: E402
from src.core.device import (CPU, autocast, grad_scaler, module_device, resolve_device, to_device,  # noqa: E402
                             to_numpy)
from src.data.object_store import ObjectStore  # noqa: E402
from src.data.rooms import generate_room  # noqa: E402
from segmentation.bundle import load_seg_bundle  # noqa: E402
from src.stages.seg import gt_instance_masks  # noqa: E402


def peak_rss_mb() -> float:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0  # Linux reports KiB


def make_rooms(n: int) -> list:
    cfg = load_config(["experiment=quick"]).data  # quick objects; rooms are 20000 points as in the paper
    store = ObjectStore(cfg, 0)
    return [generate_room(store, cfg, "test", 50_000 + i) for i in range(n)]


def peak_gpu_mb(device: torch.device) -> dict:
    """Peak CUDA memory allocated so far (a column only on a CUDA device)."""
    return {"peak_gpu_mb": torch.cuda.max_memory_allocated(device) / 2 ** 20} if device.type == "cuda" else {}


def time_inference(name: str, model: SegmentationModel, rooms: list) -> dict:
    device = module_device(model)

    def segment(room):  # reading the result back to numpy also waits for the device
        masks, scores = model.segment_scene(room)
        return to_numpy(masks), to_numpy(scores)

    segment(rooms[0])  # warm-up
    seconds = []
    for room in rooms:
        t0 = time.perf_counter()
        segment(room)
        seconds.append(time.perf_counter() - t0)
    return {"name": name, "parameters": sum(p.numel() for p in model.parameters()), "rooms": len(rooms),
            "n_points": int(rooms[0].num_points), "infer_median_s": float(np.median(seconds)),
            "infer_p90_s": float(np.percentile(seconds, 90)), "peak_rss_mb_inference": peak_rss_mb(),
            **peak_gpu_mb(device)}


STAGES = ("seg.voxelize", "seg.kernel_maps", *(f"seg.level{l}.{d}" for l in range(6) for d in ("down", "up")),
          "seg.head", "seg.postprocess")


def time_breakdown(model: SegmentationModel, rooms: list) -> dict:
    """Milliseconds per room in each labelled stage (torch.profiler over the rooms, after a warm-up;
    kernel maps are also inside the level that first needs them). Profiling adds its own overhead."""
    from torch.profiler import ProfilerActivity, profile

    model.segment_scene(rooms[0])
    with profile(activities=[ProfilerActivity.CPU]) as prof:
        for room in rooms:
            model.segment_scene(room)
    spent = {e.key: e.cpu_time_total / 1e3 / len(rooms) for e in prof.key_averages()}
    return {k: spent[k] for k in STAGES if k in spent}


def time_training(row: dict, model: SegmentationModel, seg_cfg, rooms: list, train_steps: int,
                  amp: str = "off") -> dict:
    if train_steps:
        device = module_device(model)
        bs = int(seg_cfg.batch_size)
        criterion = build_criterion(seg_cfg.loss)
        optimiser = torch.optim.AdamW(model.parameters(), lr=1e-4)
        scaler = grad_scaler(device, amp)
        rng = np.random.default_rng(0)
        model.train()
        times = []
        for step in range(train_steps + 1):  # the first step is a warm-up
            batch = [rooms[(step * bs + k) % len(rooms)] for k in range(bs)]
            t0 = time.perf_counter()
            points = to_device([torch.from_numpy(augment_points(r.points, rng, seg_cfg.augment)) for r in batch], device)
            targets = to_device([torch.from_numpy(gt_instance_masks(r)) for r in batch], device)
            with autocast(device, amp):
                loss = criterion(model(points), targets)["loss"]
            optimiser.zero_grad(set_to_none=True)
            scaler.scale(loss).backward()
            scaler.step(optimiser)
            scaler.update()
            float(loss.detach())  # waits for the device, so the step is timed whole
            if step:
                times.append(time.perf_counter() - t0)
        model.eval()
        row.update(batch_size=bs, train_scenes_per_s=bs * len(times) / sum(times), peak_rss_mb_training=peak_rss_mb(),
                   **{f"{k}_training": v for k, v in peak_gpu_mb(device).items()})
    return row


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--rooms", type=int, default=10)
    p.add_argument("--train-steps", type=int, default=4)
    p.add_argument("--experiments", nargs="+", default=["paper", "quick"])
    p.add_argument("--checkpoint", default=None, help="also time this trained seg bundle")
    p.add_argument("--out", default="results/bench")
    p.add_argument("--device", default=CPU.type, help="where the networks run: cpu | cuda | cuda:N (default cpu)")
    p.add_argument("--amp", default="off", choices=("off", "bf16", "fp16"),
                   help="mixed precision of the training steps on CUDA (default off)")
    args = p.parse_args()
    device = resolve_device(args.device)
    torch.manual_seed(0)
    rooms = make_rooms(args.rooms)
    # all inference first, smallest model first, then training: peak RSS only grows, so each
    # column then reads as the peak of that phase up to that model
    models = []
    if args.checkpoint:
        models.append((f"{args.checkpoint} (trained)", load_seg_bundle(args.checkpoint, device)[0], None))
    for exp in sorted(args.experiments, key=lambda e: e != "quick"):
        cfg = load_config([f"experiment={exp}"])
        models.append((f"experiment={exp} (untrained)", to_device(build_model(cfg.seg, cfg.data), device).eval(), cfg.seg))
    rows = [time_inference(name, model, rooms) for name, model, _ in models]
    for row, (_, model, _) in zip(rows, models):
        row["breakdown_ms"] = time_breakdown(model, rooms)
    for row, (_, model, seg_cfg) in zip(rows, models):
        if seg_cfg is not None:
            time_training(row, model, seg_cfg, rooms, args.train_steps, args.amp)
    result = {"machine": machine(), "torch_threads": torch.get_num_threads(), "device": str(device), "amp": args.amp,
              "rows": rows}
    lines = [f"Machine: {result['machine']}, torch threads: {result['torch_threads']}, device: {device}, "
             f"amp: {args.amp} (training)", "",
             "| model | parameters | inference s/room (median, p90) | peak RSS MB, inference | "
             "training scenes/s (batch) | peak RSS MB, training |", "|---|---|---|---|---|---|"]
    for r in rows:
        train = f"{r['train_scenes_per_s']:.2f} ({r['batch_size']})" if "train_scenes_per_s" in r else "-"
        train_rss = f"{r['peak_rss_mb_training']:.0f}" if "peak_rss_mb_training" in r else "-"
        lines.append(f"| {r['name']} | {r['parameters'] / 1e6:.2f} M | {r['infer_median_s']:.3f}, {r['infer_p90_s']:.3f} | "
                     f"{r['peak_rss_mb_inference']:.0f} | {train} | {train_rss} |")
    lines += ["", "Inference time per room by stage, ms (torch.profiler; levels: l = 0 finest, down = encoder side, "
              "up = decoder side):", "", "| stage | " + " | ".join(r["name"] for r in rows) + " |",
              "|---|" + "---|" * len(rows)]
    for stage in STAGES:
        if any(stage in r["breakdown_ms"] for r in rows):
            lines.append(f"| {stage[4:]} | " + " | ".join(f"{r['breakdown_ms'].get(stage, 0.0):.1f}" for r in rows) + " |")
    lines += ["", f"{rows[0]['rooms']} synthetic rooms of {rows[0]['n_points']} points (10 queries); peak RSS is the "
              "whole process's (Python, torch and the rooms included), up to that row's phase: all inference runs "
              "first, smallest model first, then the training steps."]
    write_results(args.out, "seg", result, lines)


if __name__ == "__main__":
    main()
