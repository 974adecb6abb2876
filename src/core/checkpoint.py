"""Atomic checkpoints with clear errors for missing, corrupt or mismatched files."""
from __future__ import annotations

import os
from pathlib import Path
from typing import Any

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


def load_checkpoint(path: str | os.PathLike, expected_format: str | None = None) -> dict[str, Any]:
    """Load a checkpoint dict onto the CPU (networks copy it to their own device); raise `GrabsError` naming the file when it is missing or unreadable,
    or when its `format` is not `expected_format`."""
    path = Path(path)
    if not path.is_file():
        raise GrabsError(f"checkpoint not found: {path}")
    try:
        payload = torch.load(path, map_location=CPU, weights_only=False)
    except Exception as exc:  # pickle, zip and torch errors all mean a damaged file
        raise GrabsError(f"{path}: corrupt checkpoint ({type(exc).__name__}: {str(exc).splitlines()[0][:120]})") from None
    if not isinstance(payload, dict):
        raise GrabsError(f"{path}: not a grabs checkpoint (holds a {type(payload).__name__})")
    if expected_format is not None and payload.get("format") != expected_format:
        raise GrabsError(f"{path}: checkpoint format is {payload.get('format')!r}, expected {expected_format!r}")
    return payload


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
