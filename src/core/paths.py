"""Paths from the command line: outputs checked before any work.

An output that cannot be written (`--out` naming an existing file, a parent that is a file or
not writable, a read-only file system) is one line before anything is computed. The checks
create nothing: a command that fails later leaves no empty folder behind.
"""
from __future__ import annotations

import os
from pathlib import Path

from src.core.errors import GrabsError


def output_folder(path: str | os.PathLike, what: str = "--out", shown: str | os.PathLike | None = None) -> Path:
    """`path` as a folder that exists or can be made, and can be written; else a GrabsError naming
    `what` and `shown` (default `path`: the output the user gave, of which this is the folder)."""
    path = Path(path)
    shown = path if shown is None else shown
    existing = next(p for p in (path, *path.absolute().parents) if p.exists())
    if not existing.is_dir():
        problem = "exists and is not a folder" if existing == shown else f"{existing} is a file, not a folder"
        raise GrabsError(f"{what} {shown}: {problem}")
    if not os.access(existing, os.W_OK | os.X_OK):  # also false on a read-only file system, even for root
        raise GrabsError(f"{what} {shown}: {existing} is not writable")
    return path


def output_file(path: str | os.PathLike, what: str = "--out") -> Path:
    """An output file: its folder can be written and the file itself is not a folder."""
    path = Path(path)
    output_folder(path.parent, what, shown=path)
    if path.is_dir():
        raise GrabsError(f"{what} {path}: is a folder, not a file")
    return path


def output_stem(stem: str | os.PathLike, suffixes: tuple[str, ...] = (".md", ".csv", ".json"),
                what: str = "--out") -> Path:
    """An output stem (`<stem>.md`, `<stem>.csv`, ...): each output file can be written."""
    stem = Path(stem)
    for suffix in suffixes:
        output_file(stem.with_suffix(suffix), what)
    return stem
