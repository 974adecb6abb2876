"""Scalar logging: the run's own CSV record, mirrored through `torchrl.record.loggers`.

`logger` (top-level config key) picks the mirror:
- `csv`: the run's CSV files alone;
- `wandb`: also torchrl's `WandbLogger`, writing under `<run_dir>/wandb` (`run.wandb`: offline,
  the default, or online);
- `tensorboard`: also torchrl's `TensorboardLogger`, event files under `<run_dir>/tensorboard`.

The CSV record is written here, not by torchrl's `CSVLogger`: that logger appends `step,value`
lines to one file per scalar and cannot drop the rows a resumed run trains again, while `evaluate
curves`, the pictures and resume read one table per stream (`<run_dir>/<stream>.csv`) that ends at
the checkpoint.
"""
from __future__ import annotations

import csv
import importlib.util
import os
from pathlib import Path
from typing import Any

from omegaconf import DictConfig, OmegaConf

from src.core.atomic import atomic_path
from src.core.config_ranges import LOGGERS, WANDB_MODES
from src.core.errors import GrabsError


class RunLogger:
    """`log("train", step, loss=0.3)` appends a row to `<run_dir>/train.csv` and sends
    `train/loss` to the mirror at that step.

    The first row of a stream fixes its columns; a later row with new keys widens the file's header
    (a resumed run whose code logs more). The mirror's library is imported only when chosen.
    """

    def __init__(self, run_dir: str | os.PathLike, cfg: DictConfig | None = None, kind: str = "csv",
                 wandb_mode: str = "offline"):
        self.run_dir = Path(run_dir)
        self.run_dir.mkdir(parents=True, exist_ok=True)
        self._columns: dict[str, list[str]] = {}
        self._mirror = open_mirror(self.run_dir, cfg, kind, wandb_mode)

    @classmethod
    def for_run(cls, run_dir: str | os.PathLike, cfg: DictConfig) -> "RunLogger":
        """The logger a stage's config asks for (`logger`, `run.wandb`)."""
        return cls(run_dir, cfg, kind=str(cfg.logger), wandb_mode=str(cfg.run.wandb))

    def log(self, stream: str, step: int, **scalars: Any) -> None:
        row = {"step": int(step), **{k: _scalar(v) for k, v in scalars.items()}}
        path = self.run_dir / f"{stream}.csv"
        columns = self._columns.get(stream)
        if columns is None:
            columns = list(row)
            self._columns[stream] = columns
            new_file = not path.exists()
            if not new_file:  # resuming: keep the existing header
                with open(path, newline="") as fh:
                    columns[:] = next(csv.reader(fh), columns)
            with open(path, "a", newline="") as fh:
                if new_file:
                    csv.writer(fh).writerow(columns)
        unknown = [k for k in row if k not in columns]
        if unknown:  # a newer version logs more: widen the header, earlier rows leave those cells empty
            self._widen(path, columns, unknown)
        with open(path, "a", newline="") as fh:
            csv.DictWriter(fh, fieldnames=columns).writerow(row)
        if self._mirror is not None:
            numbers = {f"{stream}/{k}": v for k, v in row.items() if k != "step" and _is_number(v)}
            self._mirror.log_metrics(numbers, step=int(step))

    @staticmethod
    def _widen(path: Path, columns: list[str], extra: list[str]) -> None:
        """Rewrite `path` (atomically) with `columns + extra` as its header; `columns` is extended."""
        with open(path, newline="") as fh:
            rows = list(csv.DictReader(fh))
        columns += extra
        _rewrite(path, columns, rows)

    def truncate(self, stream: str, step: int, **match: Any) -> None:
        """Drop the rows of `stream` after `step` (those whose columns equal `match`, where given): a
        resumed run's log then ends at its checkpoint, and the steps it trains again are logged once."""
        path = self.run_dir / f"{stream}.csv"
        if not path.exists():
            return
        with open(path, newline="") as fh:
            reader = csv.DictReader(fh)
            columns, rows = list(reader.fieldnames or []), list(reader)
        later = lambda r: int(r["step"]) > step and all(r.get(k) == str(v) for k, v in match.items())  # noqa: E731
        kept = [r for r in rows if not later(r)]
        if len(kept) < len(rows):
            _rewrite(path, columns, kept)

    def close(self) -> None:
        if self._mirror is not None:
            finish = getattr(getattr(self._mirror, "experiment", None), "finish", None)   # wandb's run
            close = getattr(getattr(self._mirror, "experiment", None), "close", None)     # tensorboard's writer
            (finish or close or (lambda: None))()
            self._mirror = None


def open_mirror(run_dir: Path, cfg: DictConfig | None, kind: str, wandb_mode: str):
    """torchrl's logger for `kind` under `run_dir`, or None for `csv`."""
    if kind not in LOGGERS:
        raise GrabsError(f"logger must be one of {', '.join(LOGGERS)}, got {kind!r}")
    if kind == "csv":
        return None
    if kind == "wandb":
        if wandb_mode not in WANDB_MODES:
            raise GrabsError(f"run.wandb must be offline or online, got {wandb_mode!r}")
        _require("wandb", "logger=wandb")
        from torchrl.record.loggers import WandbLogger

        os.environ.setdefault("WANDB_SILENT", "true")
        return WandbLogger(exp_name=run_dir.name, offline=wandb_mode == "offline", save_dir=str(run_dir),
                           project=cfg.run.wandb_project if cfg is not None else "grabs", log_env_packages=False,
                           config=OmegaConf.to_container(cfg, resolve=True) if cfg is not None else None)
    _require("tensorboard", "logger=tensorboard")
    from torchrl.record.loggers import TensorboardLogger

    mirror = TensorboardLogger(exp_name="tensorboard", log_dir=str(run_dir))
    if cfg is not None:   # the config as text (TensorBoard's hparams take flat scalars only)
        mirror.experiment.add_text("config", "```\n" + OmegaConf.to_yaml(cfg) + "```")
    return mirror


def _require(module: str, option: str) -> None:
    if importlib.util.find_spec(module) is None:
        raise GrabsError(f"{option} needs the {module} package: pip install {module}")


def _rewrite(path: Path, columns: list[str], rows: list[dict]) -> None:
    """Replace the CSV `path` (atomically) with `columns` as its header and `rows`."""
    with atomic_path(path, suffix=".csv") as tmp:
        with open(tmp, "w", newline="") as fh:
            writer = csv.DictWriter(fh, fieldnames=columns)
            writer.writeheader()
            writer.writerows(rows)


def _scalar(value: Any) -> Any:
    if hasattr(value, "item"):
        return value.item()
    return value


def _is_number(value: Any) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool)
