"""One writer per folder: an exclusive `flock` on `<folder>/.lock`, held while the writer lives.

A run folder and a pseudo-mask buffer each take one, so two processes never write the same one
(two `train seg` with one `run.name` would interleave their logs and checkpoints). The lock is
the kernel's: it goes with the process, so a killed run leaves nothing to clean up.
"""
from __future__ import annotations

import fcntl
import os
from pathlib import Path

from src.core.errors import GrabsError

LOCK_NAME = ".lock"


class FolderLock:
    """Take `<folder>/.lock` now (the folder is made); a GrabsError naming `what` if another process holds it."""

    def __init__(self, folder: str | os.PathLike, what: str):
        self.folder = Path(folder)
        self.folder.mkdir(parents=True, exist_ok=True)
        self._fh = open(self.folder / LOCK_NAME, "w")
        try:
            fcntl.flock(self._fh, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            self._fh.close()
            raise GrabsError(f"{self.folder}: another process has this {what} open") from None

    def release(self) -> None:
        self._fh.close()

    def __enter__(self) -> "FolderLock":
        return self

    def __exit__(self, *exc) -> None:
        self.release()
