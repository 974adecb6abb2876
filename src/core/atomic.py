"""Atomic file writes: write to a temporary file beside the target, fsync, then rename.

A crash mid-write leaves the previous file (or none), never a truncated one; its temporary is
removed by `remove_temporaries` when the folder's owner starts again. Outputs get the mode a plain
`open()` would give (the umask is respected), and a replaced file keeps its mode.
"""
from __future__ import annotations

import json
import os
import stat
import tempfile
from contextlib import contextmanager
from pathlib import Path
from typing import Any, Iterator

import numpy as np

TEMP_MARK = ".tmp-"   # temporaries are `.<target name>.tmp-<random><suffix>`, beside their target


def remove_temporaries(folder: str | os.PathLike, recursive: bool = False) -> list[Path]:
    """Delete the temporaries a killed writer left in `folder` (and below it, `recursive`); returns them.
    Only for a folder this process owns (its lock held): another writer's temporary would go too."""
    folder = Path(folder)
    pattern = f".*{TEMP_MARK}*"
    stale = [p for p in (folder.rglob(pattern) if recursive else folder.glob(pattern)) if p.is_file()]
    for path in stale:
        path.unlink()
    return stale


def _umask() -> int:
    """The process's umask, read without changing it (Linux reports it in /proc; elsewhere it is
    set and restored at once)."""
    try:
        for line in Path("/proc/self/status").read_text().splitlines():
            if line.startswith("Umask:"):
                return int(line.split()[1], 8)
    except OSError:
        pass
    mask = os.umask(0o077)
    os.umask(mask)
    return mask


def _mode_for(target: Path) -> int:
    """The mode an atomic write gives `target`: a replaced file keeps its own; a new one gets what
    `open()` gives (0666 less the umask), as other tools' outputs do."""
    try:
        return stat.S_IMODE(target.stat().st_mode)
    except FileNotFoundError:
        return 0o666 & ~_umask()


@contextmanager
def atomic_path(target: str | os.PathLike, suffix: str = "") -> Iterator[Path]:
    """Yield a temporary path in the target's folder; on success it replaces `target`."""
    target = Path(target)
    target.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{target.name}{TEMP_MARK}", suffix=suffix or ".tmp", dir=target.parent)
    os.fchmod(fd, _mode_for(target))      # mkstemp's 0600, made what open() would have given
    os.close(fd)
    tmp_path = Path(tmp)
    try:
        yield tmp_path
        with open(tmp_path, "rb") as fh:
            os.fsync(fh.fileno())
        os.replace(tmp_path, target)
    finally:
        if tmp_path.exists():
            tmp_path.unlink()


def save_npz(target: str | os.PathLike, **arrays: Any) -> None:
    """`np.savez_compressed` made atomic (the temporary name keeps the `.npz` suffix numpy wants)."""
    with atomic_path(target, suffix=".npz") as tmp:
        np.savez_compressed(tmp, **arrays)


def write_text(target: str | os.PathLike, text: str) -> None:
    with atomic_path(target) as tmp:
        tmp.write_text(text)


def write_json(target: str | os.PathLike, payload: Any) -> None:
    write_text(target, json.dumps(payload, indent=2, sort_keys=True) + "\n")
