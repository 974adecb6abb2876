"""Collect the GPU check's JSON files (scripts/gpu_check.sh) into one summary.

  python scripts/gpu_summary.py results/gpu   -> results/gpu/gpu_check.json and gpu_check.md

Reads device.json, smoke_pipeline.json, seg.json (bench_seg), prior_step.json (bench_prior_step),
reward.json (bench_reward) and ppo.json (bench_rl) from the folder and keeps the numbers the
README's GPU section quotes, each beside its source file.
"""
from __future__ import annotations

import json
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from src.core.atomic import write_json, write_text  # noqa: E402

PAPER_SEG_INFERENCE_S = 0.092  # the paper's segmentation inference per scene, on an RTX 3090


def read(folder: Path, name: str) -> dict:
    path = folder / name
    if not path.is_file():
        raise SystemExit(f"gpu_summary: {path} is missing (did that step of scripts/gpu_check.sh run?)")
    return json.loads(path.read_text())


def summarise(folder: Path) -> dict:
    seg = next(r for r in read(folder, "seg.json")["rows"] if r["name"].startswith("experiment=paper"))
    device = read(folder, "device.json")["device"]
    rows = read(folder, "prior_step.json")["rows"]
    steps = {r["stage"]: r for r in rows if r["device"] == device}
    cpu_steps = {r["stage"]: r for r in rows if r["device"] != device}   # the reference device, if timed
    reward = read(folder, "reward.json")
    ppo = read(folder, "ppo.json")["results"]
    agent = next(v for k, v in ppo.items() if k != "random")
    out = {**read(folder, "device.json"), **read(folder, "smoke_pipeline.json"),
           "seg_inference_s_per_room_paper_size": seg["infer_median_s"], "seg_rooms_points": seg["n_points"],
           "seg_inference_vs_paper_rtx3090": seg["infer_median_s"] / PAPER_SEG_INFERENCE_S,
           "f_G_step_s_paper_size": steps["generative"]["step_median_s"],
           "f_R_step_s_paper_size": steps["orientation"]["step_median_s"],
           "reward_containers_per_s": reward["batched_per_s"], "reward_containers": reward["containers"],
           "ppo_iteration_s_quick": agent["train_seconds"] / agent["iterations"]}
    for stage, key in (("generative", "f_G"), ("orientation", "f_R")):
        if stage in cpu_steps:
            out[f"{key}_step_s_paper_size_cpu"] = cpu_steps[stage]["step_median_s"]
    return out


def cpu_ratio(s: dict, key: str) -> str:
    cpu = s.get(f"{key}_step_s_paper_size_cpu")
    return "" if cpu is None else f" (CPU {cpu:.2f} s: {cpu / s[f'{key}_step_s_paper_size']:.0f}x)"


def main(argv: list[str]) -> int:
    folder = Path(argv[0] if argv else "results/gpu")
    s = summarise(folder)
    lines = [f"GPU check on {s['device']}: {s['gpu'] or 'no GPU (a CPU dry run)'} (torch {s['torch']}, CUDA {s['cuda']})", "",
             "| measurement | value |", "|---|---|",
             f"| smoke pipeline, every stage on {s['device']} | {s['smoke_pipeline_seconds']} s |",
             f"| segmentation inference, paper size, {s['seg_rooms_points']}-point room | "
             f"{s['seg_inference_s_per_room_paper_size']:.3f} s ({s['seg_inference_vs_paper_rtx3090']:.2f}x the paper's 0.092 s) |",
             f"| f_G training step, paper size | {s['f_G_step_s_paper_size']:.3f} s{cpu_ratio(s, 'f_G')} |",
             f"| f_R training step, paper size | {s['f_R_step_s_paper_size']:.3f} s{cpu_ratio(s, 'f_R')} |",
             f"| reward service, {s['reward_containers']} containers in batches of 50 | {s['reward_containers_per_s']:.1f} containers/s |",
             f"| one PPO iteration (experiment=quick, collection + update) | {s['ppo_iteration_s_quick']:.2f} s |"]
    write_json(folder / "gpu_check.json", s)
    write_text(folder / "gpu_check.md", "\n".join(lines) + "\n")
    print("\n".join(lines))
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
