"""The one place that turns the config's `device` and `amp` into torch objects.

Stage code never names a device itself: it asks `resolve_device(cfg.device)` once, builds its
networks there (`to_device`), moves network inputs with `to_device` and reads results back to
numpy with `to_numpy`. Random draws stay on CPU generators (then move), so a seed gives the same
draws on every device. Checkpoints are always loaded onto the CPU first (`map_location`) and then
copied into networks wherever they live, so a bundle trained on a GPU runs on a CPU and back.
"""
from __future__ import annotations

from contextlib import nullcontext

import numpy as np
import torch

from src.core.errors import GrabsError

CPU = torch.device("cpu")
AMP_DTYPES = {"off": None, "bf16": torch.bfloat16, "fp16": torch.float16}


def resolve_device(name) -> torch.device:
    """`cpu`, `cuda` or `cuda:N` -> torch.device; a one-line error when CUDA is asked for but absent."""
    if isinstance(name, torch.device):
        device = name
    else:
        try:
            device = torch.device(str(name))
        except RuntimeError:
            raise GrabsError(f"device={name!r} is not a device; use cpu, cuda or cuda:N") from None
    if device.type not in ("cpu", "cuda"):
        raise GrabsError(f"device={name!r} is not supported; use cpu, cuda or cuda:N")
    if device.type == "cuda":
        if not torch.cuda.is_available():
            raise GrabsError(f"device={name!r} but this torch build sees no CUDA GPU "
                             f"(torch {torch.__version__}; `make setup GPU=1` installs a CUDA build)")
        if device.index is not None and device.index >= torch.cuda.device_count():
            raise GrabsError(f"device={name!r} but only {torch.cuda.device_count()} CUDA device(s) exist")
    return device


def module_device(module: torch.nn.Module) -> torch.device:
    """The device of a module's first parameter or buffer (CPU for a module with neither)."""
    for t in (*module.parameters(), *module.buffers()):
        return t.device
    return CPU


def to_device(x, device: torch.device):
    """Move a module, tensor, TensorDict, or a dict/list/tuple of them to `device` (others pass)."""
    if isinstance(x, (torch.nn.Module, torch.Tensor)) or hasattr(x, "to") and hasattr(x, "batch_size"):
        return x.to(device)
    if isinstance(x, dict):
        return {k: to_device(v, device) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return type(x)(to_device(v, device) for v in x)
    return x


def to_numpy(x: torch.Tensor) -> np.ndarray:
    """A tensor on any device -> a numpy array (detached, on the host)."""
    return x.detach().to(CPU).numpy()


def precision(amp) -> str:
    """The config's `amp` -> off | bf16 | fp16 (YAML reads a bare `off` as false, which means off)."""
    value = "off" if amp is None or amp is False or str(amp).lower() in ("false", "off") else str(amp)
    if value not in AMP_DTYPES:
        raise GrabsError(f"amp={amp!r} is not a precision; use one of {', '.join(AMP_DTYPES)}")
    return value


def autocast(device: torch.device, amp="off"):
    """Mixed precision for the forward passes: torch.autocast on CUDA with `amp` bf16 | fp16,
    a no-op on CPU and with `off`."""
    dtype = AMP_DTYPES[precision(amp)]
    if dtype is None or device.type != "cuda":
        return nullcontext()
    return torch.autocast(device_type="cuda", dtype=dtype)


def scaled_step(loss: torch.Tensor, optimiser: torch.optim.Optimizer, scaler: torch.amp.GradScaler,
                parameters, max_norm: float) -> None:
    """One optimiser step through `scaler`: backward of the scaled loss, unscale, clip the true
    gradients to `max_norm`, step (skipped by an fp16 scaler on inf/NaN gradients), update the scale.
    With a disabled scaler this is backward, clip, step. The caller zeroes the gradients."""
    scaler.scale(loss).backward()
    scaler.unscale_(optimiser)
    torch.nn.utils.clip_grad_norm_(parameters, max_norm)
    scaler.step(optimiser)
    scaler.update()


def grad_scaler(device: torch.device, amp="off") -> torch.amp.GradScaler:
    """A loss scaler for fp16 on CUDA (disabled otherwise: `scale` and `step` pass through)."""
    return torch.amp.GradScaler("cuda", enabled=device.type == "cuda" and precision(amp) == "fp16")
