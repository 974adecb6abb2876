"""Paths from the command line and from data: outputs checked before any work, and names kept
inside the folder they belong to.

An output that cannot be written (`--out` naming an existing file, a parent that is a file or
not writable, a read-only file system, /proc) is one line before anything is computed. The check
is a real write: a temporary file made and removed in the nearest folder that exists, so it
leaves nothing behind, not even an empty folder for a command that fails later.

A name that comes from data or a config (a scene id that names a picture, `run.name`, a mask
file in a prediction index) may not leave its folder: an absolute path, `..` or a separator
where one file name belongs is one line, never a file written or read elsewhere.
"""
from __future__ import annotations

import os
import tempfile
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
    try:                        # os.access says yes to root on /proc and /sys, where no file can be made
        fd, probe = tempfile.mkstemp(prefix=".grabs-write-check-", dir=existing)
        os.close(fd)
        os.unlink(probe)
    except OSError as exc:
        raise GrabsError(f"{what} {shown}: {existing} is not writable ({exc.strerror or type(exc).__name__})") from None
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


def file_name(name: str, what: str) -> str:
    """`name` as one file name: no separator, not empty, not starting with `.` (so never `..`, and
    never hidden among an atomic writer's temporaries); else a GrabsError naming `what`."""
    text = str(name)
    if not text or text.startswith(".") or any(c in text for c in "/\\\0") or not text.isprintable():
        raise GrabsError(f"{what} {text!r} cannot name a file (one name: no '/', not starting with '.')")
    return text


def scene_file(folder: str | os.PathLike, scene_id: str, suffix: str) -> Path:
    """`<folder>/<scene_id><suffix>`, the scene id checked by `file_name` (ids come from data)."""
    return Path(folder) / f"{file_name(scene_id, 'scene id')}{suffix}"


def inside(root: str | os.PathLike, relative: str, what: str) -> Path:
    """`root / relative` where that stays inside `root` (after resolving `..` and links); else a
    GrabsError naming `what`."""
    root = Path(root)
    if Path(relative).is_absolute():
        raise GrabsError(f"{what}: {relative!r} is an absolute path; only paths inside {root} are allowed")
    target = root / relative
    if not target.resolve().is_relative_to(root.resolve()) or target.resolve() == root.resolve():
        raise GrabsError(f"{what}: {relative!r} leads outside {root}" if not target.resolve().is_relative_to(root.resolve())
                         else f"{what}: {relative!r} names {root} itself, not a path inside it")
    return target
