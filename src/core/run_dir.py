"""Run directories: one folder per run with the resolved config, CSV logs and checkpoints."""
from __future__ import annotations

import time
from pathlib import Path

from omegaconf import DictConfig

from src.core.atomic import write_text
from src.core.config import config_to_yaml


def create_run_dir(cfg: DictConfig, stage: str) -> Path:
    """Create `<run.root>/<name>` (name defaults to `<stage>-<experiment>-s<seed>-<time>`).

    Writes `config.yaml` (resolved) and makes `checkpoints/`. An explicit `run.name` that
    already exists is reused, which is how a run resumes.
    """
    name = cfg.run.name or f"{stage}-{cfg.choices.experiment}-s{cfg.seed}-{time.strftime('%Y%m%d-%H%M%S')}"
    run_dir = Path(cfg.run.root) / name
    (run_dir / "checkpoints").mkdir(parents=True, exist_ok=True)
    write_text(run_dir / "config.yaml", config_to_yaml(cfg))
    return run_dir
