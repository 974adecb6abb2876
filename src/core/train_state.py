"""A training loop's state in one atomic checkpoint and back: the one save and resume of the RL,
segmentation and prior stages.

`parts` maps a checkpoint key to what holds state there: an `nn.Module`, an optimiser, a grad
scaler, a numpy `Generator`, a `torch.Generator`, or `TORCH_RNG` (torch's global generator). Each
is written as its own state (weights, moments, loss scale, bit-generator state) under its key,
beside the plain values of `extra`, and read back into the same objects.
"""
from __future__ import annotations

from pathlib import Path
from typing import Any, Iterable

import numpy as np
import torch
from torch import nn

from src.core.checkpoint import load_checkpoint, load_weights, save_checkpoint

TORCH_RNG = "torch-global-rng"     # stands for torch's global generator in `parts`


def _state_of(holder: Any) -> Any:
    if holder is TORCH_RNG:
        return torch.get_rng_state()
    if isinstance(holder, np.random.Generator):
        return holder.bit_generator.state
    if isinstance(holder, torch.Generator):
        return holder.get_state()
    return holder.state_dict()           # modules, optimisers, grad scalers


def _restore(holder: Any, state: Any, path: Path, key: str) -> None:
    if holder is TORCH_RNG:
        torch.set_rng_state(state)
    elif isinstance(holder, np.random.Generator):
        holder.bit_generator.state = state
    elif isinstance(holder, torch.Generator):
        holder.set_state(state)
    elif isinstance(holder, nn.Module):
        load_weights(holder, state, path, key)        # names the missing or unexpected keys
    elif isinstance(holder, torch.amp.GradScaler):
        if holder.is_enabled() and state:             # fp16's loss scale; empty when the scaler is off
            holder.load_state_dict(state)
    else:
        holder.load_state_dict(state)                 # optimisers: their state follows the parameters' device


def save_train_state(path: Path, fmt: str, parts: dict[str, Any], **extra: Any) -> Path:
    """Write `parts`' states and `extra` (plain values) to `path` atomically, with `fmt` as its format."""
    return save_checkpoint(path, {"format": fmt, **extra, **{k: _state_of(h) for k, h in parts.items()}})


def resume_train_state(path: Path, fmt: str, parts: dict[str, Any], required: Iterable[str] = (),
                       optional: Iterable[str] = ()) -> dict | None:
    """Read `path` (format `fmt`) back into `parts`; returns the whole checkpoint (its `extra` values
    too), or None when there is none. Every key of `parts` and of `required` must be in it, except
    `optional` ones and grad scalers (an older checkpoint may lack them), which are then left as they are."""
    if not path.exists():
        return None
    skip = set(optional)
    needed = [k for k, h in parts.items() if k not in skip and not isinstance(h, torch.amp.GradScaler)]
    state = load_checkpoint(path, fmt, (*needed, *required))
    for key, holder in parts.items():
        if key in state:
            _restore(holder, state[key], path, key)
    return state
