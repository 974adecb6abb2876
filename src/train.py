"""`python -m src.train STAGE [overrides...]` — dispatch only.

  python -m src.train data experiment=demo                 # objects, rooms and pictures
  python -m src.train prior prior=vae experiment=quick     # f_R, then f_G (resume: same run.name)
  python -m src.train seg seg.targets=gt experiment=quick  # segmentation branch (gt = supervised upper bound)
  python -m src.train rl experiment=quick rl.prior_checkpoint=runs/<prior run>/checkpoints/prior.pt
  python -m src.train joint ...                            # RL and segmentation through one backbone
  python -m src.train pipeline experiment=quick            # every stage, the baselines and the results table
  python -m src.train random_masks rl.prior_checkpoint=... # ablation (3): random cylinders -> pseudo masks
  python -m src.train data policy=pointnet rl.ppo.clip=0.2 experiment=smoke --print-config

Each run gets a run directory under `run.root` with the resolved `config.yaml`, CSV logs and
checkpoints, locked while it runs; starting the same `run.name` again resumes it with the same
config (src/core/run_dir.py). Stages are added here as they are built.

  torchrun --nproc-per-node 2 -m src.train seg ...          # data-parallel training (seg, prior)
"""
from __future__ import annotations

import argparse
import importlib

from src.core import distributed
from src.core.config import CONFIG_DIR, config_to_yaml, group_choices, load_config
from src.core.errors import GrabsError, run_cli
from src.core.run_banner import stage_banner
from src.core.run_dir import open_run_dir, record_config
from src.core.seeding import seed_everything


# stages that train data-parallel under torchrun (the others run in one process)
DATA_PARALLEL = ("seg", "prior")

# command -> (module, function(cfg, run_dir) -> summary); imported only when the command runs
COMMANDS = {
    "data": ("src.stages.data", "run_data_stage"),
    "prior": ("src.stages.prior", "train_prior"),
    "seg": ("src.stages.seg", "train_seg"),
    "rl": ("src.rl.trainer", "train_rl"),
    "joint": ("src.rl.trainer", "train_rl"),                  # with rl.joint=true
    "pipeline": ("src.stages.pipeline", "run_pipeline"),
    "random_masks": ("src.baselines.random_containers", "run_random_containers"),
}
# stages whose parts train in folders of their own, with configs of their own, each checked and
# recorded there: the whole run's config.yaml is written here, as it is, once it has finished
WHOLE_RUN_CONFIG = ("pipeline",)


def experiments_help() -> str:
    """One line per experiment: its name and the first line of its file's header comment."""
    lines = ["experiments (experiment=NAME, applied last; default paper):"]
    for name in group_choices("experiment"):
        first = (CONFIG_DIR / "experiment" / f"{name}.yaml").read_text().split("\n", 1)[0]
        lines.append(f"  {name:28s} {first.lstrip('#').strip()}")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m src.train", description="Train a stage of the GrabS pipeline.",
                                epilog=experiments_help(), formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("stage", help=f"one of: {', '.join(COMMANDS)}")
    p.add_argument("overrides", nargs="*", help="group choices and dotted overrides, e.g. experiment=smoke rl.ppo.clip=0.2")
    p.add_argument("--print-config", action="store_true", help="print the resolved config and exit")
    args = p.parse_intermixed_args(argv)  # options may sit between the overrides
    if args.stage not in COMMANDS:
        raise GrabsError(f"unknown stage '{args.stage}'; available: {', '.join(COMMANDS)}")
    cfg = load_config(args.overrides)
    if args.stage == "joint":                                 # `train rl` with rl.joint=true
        cfg = load_config([*args.overrides, "rl.joint=true"])
    if args.stage == "pipeline" and cfg.run.name is None:     # a fixed name, so that a rerun resumes
        cfg = load_config([*args.overrides, f"run.name=pipeline-{cfg.choices.experiment}"])
    if args.print_config:
        print(config_to_yaml(cfg), end="")
        return 0
    if distributed.world_size() > 1 and args.stage not in DATA_PARALLEL:
        raise GrabsError(f"stage '{args.stage}' runs in one process; under torchrun: {', '.join(DATA_PARALLEL)}")
    ranks, device = distributed.init_distributed(cfg.device)
    lock = None
    try:
        if device != cfg.device:                               # cuda -> cuda:LOCAL_RANK under torchrun
            cfg = load_config([*args.overrides, f"device={device}"])
        seed_everything(int(cfg.seed), bool(cfg.run.deterministic))
        # rank 0 makes and locks the run directory (its name may hold the time) and tells the others
        if ranks.is_main:
            run_dir, lock = open_run_dir(cfg, args.stage)
        run_dir = ranks.broadcast(run_dir if ranks.is_main else None)
        if ranks.is_main:
            print(stage_banner(cfg, args.stage))
            print(f"run directory: {run_dir}")
        module, function = COMMANDS[args.stage]
        if args.stage == "pipeline" and cfg.data.kind == "scans":   # your own scans: src/stages/scans_pipeline.py
            module, function = "src.stages.scans_pipeline", "run_scans_pipeline"
        result = getattr(importlib.import_module(module), function)(cfg, run_dir)
        if ranks.is_main and args.stage in WHOLE_RUN_CONFIG:
            record_config(run_dir, cfg, compare=False)
        if ranks.is_main:
            for key, value in (result or {}).items():
                print(f"  {key}: {value:.4g}" if isinstance(value, float) else f"  {key}: {value}")
        # every rank finishes before any tears the group down: a rank whose peers (rank 0 holds the
        # store) have already exited can abort inside gloo's teardown
        ranks.barrier()
    finally:
        distributed.shutdown()
        if lock is not None:
            lock.release()
    return 0


if __name__ == "__main__":
    run_cli(main)
