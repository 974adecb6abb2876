"""Scalar logging: one CSV per stream in the run directory, mirrored to wandb when enabled."""
from __future__ import annotations

import csv
import os
from pathlib import Path
from typing import Any

from omegaconf import DictConfig, OmegaConf

from src.core.atomic import atomic_path


class RunLogger:
    """`log("train", step, loss=0.3)` appends a row to `<run_dir>/train.csv`.

    The first row of a stream fixes its columns; a later row with new keys widens the file's header
    (a resumed run whose code logs more). wandb (`run.wandb`: offline | online |
    disabled) is imported only when enabled and writes under the run directory.
    """

    def __init__(self, run_dir: str | os.PathLike, cfg: DictConfig | None = None, mode: str = "disabled"):
        self.run_dir = Path(run_dir)
        self.run_dir.mkdir(parents=True, exist_ok=True)
        self._columns: dict[str, list[str]] = {}
        self._wandb = None
        if mode not in ("offline", "online", "disabled"):
            raise ValueError(f"run.wandb must be offline, online or disabled, got {mode!r}")
        if mode != "disabled":
            os.environ.setdefault("WANDB_SILENT", "true")
            import wandb

            self._wandb = wandb.init(
                project=cfg.run.wandb_project if cfg is not None else "grabs",
                dir=str(self.run_dir),
                mode=mode,
                name=self.run_dir.name,
                config=OmegaConf.to_container(cfg, resolve=True) if cfg is not None else None,
            )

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
        if self._wandb is not None:
            self._wandb.log({f"{stream}/{k}": v for k, v in row.items() if k != "step"}, step=int(step))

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
        if self._wandb is not None:
            self._wandb.finish()
            self._wandb = None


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
