"""Atomic checkpoints with clear errors for missing, corrupt, unsafe or mismatched files.

Checkpoints are loaded with `torch.load(weights_only=True)`: tensors, numbers, strings and plain
containers only. A file whose pickle names any other global (a class, `os.system`, `exec`) is
refused before any of it runs, so a checkpoint from someone else cannot run code
(docs/safety.md); a plain pickle (`pickle.dump`) is refused as not a weights-only checkpoint. What a bundle stores must therefore be plain: no numpy arrays, no dataclasses.
"""
from __future__ import annotations

import os
import pickle
import warnings
import zipfile
from pathlib import Path
from typing import Any, Iterable

import torch
from torch import nn

from src.core.atomic import atomic_path
from src.core.device import CPU
from src.core.errors import GrabsError


def save_checkpoint(path: str | os.PathLike, payload: dict[str, Any]) -> Path:
    """torch.save to a temporary file beside `path`, then rename (never a half-written file)."""
    with atomic_path(path, suffix=".pt") as tmp:
        torch.save(payload, tmp)
    return Path(path)


def load_checkpoint(path: str | os.PathLike, expected_format: str | None = None,
                    required: Iterable[str] = ()) -> dict[str, Any]:
    """Load a checkpoint dict onto the CPU (networks copy it to their own device); raise `GrabsError`
    naming the file when it is missing, unreadable or unsafe, when its `format` is not
    `expected_format`, or when it lacks one of the `required` keys."""
    path = Path(path)
    if not path.is_file():
        raise GrabsError(f"checkpoint not found: {path}")
    try:
        with warnings.catch_warnings():     # torch warns of a plain pickle's protocol before refusing it
            warnings.filterwarnings("ignore", "Detected pickle protocol", UserWarning)
            payload = torch.load(path, map_location=CPU, weights_only=True)
    except pickle.UnpicklingError as exc:  # the restricted unpickler stopped: unsafe, or damaged
        unsafe = _unsafe_globals(path)
        if unsafe:
            raise GrabsError(f"{path}: refused: the checkpoint holds code or objects ({', '.join(unsafe[:3])}), not only "
                             "weights (a checkpoint may hold tensors, numbers, strings, lists and dicts)") from None
        if _plain_pickle(path):
            raise GrabsError(f"{path}: refused: not a weights-only checkpoint (a plain pickle, not a torch.save file)") from None
        raise GrabsError(f"{path}: corrupt checkpoint (UnpicklingError: {_reason(exc)})") from None
    except Exception as exc:  # pickle, zip and torch errors all mean a damaged file
        raise GrabsError(f"{path}: corrupt checkpoint ({type(exc).__name__}: {str(exc).splitlines()[0][:120]})") from None
    if not isinstance(payload, dict):
        raise GrabsError(f"{path}: not a grabs checkpoint (holds a {type(payload).__name__})")
    if expected_format is not None and payload.get("format") != expected_format:
        raise GrabsError(f"{path}: checkpoint format is {payload.get('format')!r}, expected {expected_format!r}")
    missing = [k for k in required if k not in payload]
    if missing:
        raise GrabsError(f"{path}: incomplete {payload.get('format') or 'grabs'} checkpoint: no {', '.join(missing)}")
    return payload


def _plain_pickle(path: Path) -> bool:
    """A pickle written by `pickle.dump` (or torch's old non-zip format), not a torch.save zip file."""
    with open(path, "rb") as fh:
        return fh.read(1) == pickle.PROTO and not zipfile.is_zipfile(path)


def _unsafe_globals(path: Path) -> list[str]:
    """The globals outside the weights-only set that a checkpoint's pickle names, read without running any."""
    try:
        return list(torch.serialization.get_unsafe_globals_in_checkpoint(path))
    except Exception:  # not even a readable pickle: damaged, not unsafe
        return []


def _reason(exc: Exception) -> str:
    """The line of torch's many-line weights-only error that names the problem."""
    lines = [line.strip() for line in str(exc).splitlines() if line.strip()] or [type(exc).__name__]
    after = [i + 1 for i, line in enumerate(lines[:-1]) if line.startswith("Please file an issue") or line.endswith("WeightsUnpickler error:")]
    return lines[after[-1] if after else 0][:120]


def load_weights(module: nn.Module, state: dict, path: str | os.PathLike, what: str) -> None:
    """`module.load_state_dict(state)` with a one-line error naming the file and the first mismatch."""
    own = module.state_dict()
    missing = [k for k in own if k not in state]
    unexpected = [k for k in state if k not in own]
    if missing or unexpected:
        raise GrabsError(f"{path}: {what} weights do not match this model (missing {missing[:3]}, unexpected {unexpected[:3]})")
    for k, v in state.items():
        if tuple(v.shape) != tuple(own[k].shape):
            raise GrabsError(f"{path}: {what} weight '{k}' has shape {tuple(v.shape)}, this config builds {tuple(own[k].shape)}")
    module.load_state_dict(state)
