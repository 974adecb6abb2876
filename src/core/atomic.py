"""Atomic file writes: write to a temporary file beside the target, fsync, then rename.

A crash mid-write leaves the previous file (or none), never a truncated one.
"""
from __future__ import annotations

import json
import os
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


@contextmanager
def atomic_path(target: str | os.PathLike, suffix: str = "") -> Iterator[Path]:
    """Yield a temporary path in the target's folder; on success it replaces `target`."""
    target = Path(target)
    target.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{target.name}{TEMP_MARK}", suffix=suffix or ".tmp", dir=target.parent)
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
