"""Run directories: one folder per run with its resolved config, CSV logs and checkpoints.

The rules that keep runs apart (docs/safety.md):
- One process per run folder: `open_run_dir` takes the folder's lock (src/core/folder_lock.py) for
  the life of the process; a second process with the same `run.name` is a one-line error.
- Opening removes the temporaries a killed writer left anywhere in the folder.
- Resuming compares the config with the run's own `config.yaml` (`check_config`, the first thing
  a stage's trainer does, with the config it trains with). A difference in a key that changes the
  result is a one-line error naming the keys, unless `run.allow_config_change=true` (the earlier
  config is then kept as `config.<k>.yaml`). Keys that do not change what a run computes
  (`OPERATIONAL`), the budgets a longer run continues with (`BUDGETS`) and the keys a stage applies
  afresh at its end (a trainer's `final`: the segmentation bundle's post-processing) may change.
- `config.yaml` is written by `record_config` when the stage has set up and starts its work, so a
  run that fails at once leaves no config behind (and none overwritten).
"""
from __future__ import annotations

import time
from fnmatch import fnmatchcase
from pathlib import Path
from typing import Any

from omegaconf import DictConfig, OmegaConf

from src.core.atomic import remove_temporaries, write_text
from src.core.config import config_to_yaml
from src.core.errors import GrabsError
from src.core.folder_lock import FolderLock
from src.core.paths import inside, output_folder

CONFIG_NAME = "config.yaml"
# where and how a run reports, not what it computes (seg.network_seeds: read by the pipeline alone,
# which trains one folder per network seed)
OPERATIONAL = ("choices.*", "logger", "run.root", "run.name", "run.wandb", "run.wandb_project", "run.progress", "run.results",
               "run.allow_config_change", "data.cache_dir", "rl.collector.tcp_port", "rl.collector.priors_port",
               "rl.collector.slurm.*", "seg.network_seeds")
# budgets: a run resumed with more epochs or iterations continues the same run (seg.epochs only with
# the constant schedule: onecycle's learning rates depend on it)
BUDGETS = ("seg.epochs", "rl.iterations", "prior.iterations", "prior.orientation.iterations",
           "prior.diffusion.iterations", "seg.checkpoint_every", "prior.checkpoint_every", "prior.log_every")


def open_run_dir(cfg: DictConfig, stage: str) -> tuple[Path, FolderLock]:
    """Lock `<run.root>/<name>` (name defaults to `<stage>-<experiment>-s<seed>-<time>`), remove
    stale temporaries, make `checkpoints/`. Returns the folder and its lock (hold it until the run
    ends). An explicit `run.name` that exists is resumed."""
    name = cfg.run.name or f"{stage}-{cfg.choices.experiment}-s{cfg.seed}-{time.strftime('%Y%m%d-%H%M%S')}"
    output_folder(cfg.run.root, "run.root")                # a folder that exists or can be made, and written
    run_dir = output_folder(inside(cfg.run.root, str(name), "run.name"), "run.name")   # never outside run.root
    lock = FolderLock(run_dir, "run folder")
    try:
        remove_temporaries(run_dir, recursive=True)
        (run_dir / "checkpoints").mkdir(exist_ok=True)
    except BaseException:
        lock.release()
        raise
    return run_dir, lock


def _flat(tree: Any, prefix: str = "") -> dict[str, Any]:
    if not isinstance(tree, dict) or not tree:
        return {prefix[:-1]: tree}
    return {k: v for key, value in tree.items() for k, v in _flat(value, f"{prefix}{key}.").items()}


def _may_change(key: str, cfg: dict, final: tuple[str, ...]) -> bool:
    if any(fnmatchcase(key, p) for p in (*OPERATIONAL, *final)):
        return True
    if key == "seg.epochs":
        return cfg.get("seg.schedule") == "constant"
    return key in BUDGETS


def changed_keys(old: dict, new: DictConfig, final: tuple[str, ...] = ()) -> list[str]:
    """Keys of both configs whose values differ and change the result (keys only one has: options
    added or removed since, which take their defaults, are not differences)."""
    before, now = _flat(old), _flat(OmegaConf.to_container(new, resolve=True))
    return sorted(k for k in before.keys() & now.keys() if before[k] != now[k] and not _may_change(k, now, final))


def _recorded(run_dir: Path) -> dict | None:
    path = run_dir / CONFIG_NAME
    if not path.is_file():
        return None
    try:
        return OmegaConf.to_container(OmegaConf.load(path), resolve=False)
    except Exception as exc:  # a damaged config.yaml: the run cannot be resumed safely
        raise GrabsError(f"{path}: unreadable run config ({type(exc).__name__}); start a new run.name") from None


def check_config(run_dir: Path, cfg: DictConfig, final: tuple[str, ...] = ()) -> list[str]:
    """The result-changing keys in which `cfg` differs from the run's `config.yaml` (none for a new
    run); a GrabsError naming them unless `run.allow_config_change` is true. `final`: patterns of
    the keys the stage applies afresh at its end, from its saved state, so they may change."""
    old = _recorded(Path(run_dir))
    changed = [] if old is None else changed_keys(old, cfg, final)
    if changed and not bool(cfg.run.allow_config_change):
        shown = ", ".join(f"{k} ({_flat(old)[k]!r} -> {OmegaConf.select(cfg, k)!r})" for k in changed[:4])
        more = f" and {len(changed) - 4} more" if len(changed) > 4 else ""
        raise GrabsError(f"{Path(run_dir) / CONFIG_NAME}: resuming with another config: {shown}{more}; "
                         "start a new run.name, or pass run.allow_config_change=true")
    return changed


def record_config(run_dir: str | Path, cfg: DictConfig, final: tuple[str, ...] = (), compare: bool = True) -> Path:
    """Write the run's `config.yaml`: called when the stage starts its work. A changed config
    (allowed by `run.allow_config_change`) keeps the earlier one as `config.<k>.yaml`. compare=False:
    a run whose parts check their own folders (the pipeline) records its config as it is."""
    run_dir = Path(run_dir)
    path = run_dir / CONFIG_NAME
    if compare and check_config(run_dir, cfg, final):
        k = next(i for i in range(1, 10_000) if not (run_dir / f"config.{i}.yaml").exists())
        path.rename(run_dir / f"config.{k}.yaml")
    write_text(path, config_to_yaml(cfg))
    return path
