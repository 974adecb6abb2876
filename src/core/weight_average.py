"""An exponential moving average of a network's weights (our option `prior.ema_decay`; 0 = off).

torch's `AveragedModel` with `get_ema_multi_avg_fn` keeps the average (parameters and buffers,
such as a BatchNorm's running statistics); this module adds what training needs around it: an
average that starts from a network's current weights, its checkpoint state, and `weights_of`, a
context in which the network itself carries the averaged weights (validation, the final bundle)
and gets its own weights back afterwards.
"""
from __future__ import annotations

from contextlib import contextmanager

import torch
from torch.optim.swa_utils import AveragedModel, get_ema_multi_avg_fn


def make_average(model: torch.nn.Module, decay: float) -> AveragedModel | None:
    """The EMA of `model` with `decay` in (0, 1), starting from its current weights; None when 0."""
    decay = float(decay)
    if decay == 0.0:
        return None
    if not 0.0 < decay < 1.0:
        raise ValueError(f"prior.ema_decay must be 0 (off) or in (0, 1), got {decay}")
    average = AveragedModel(model, multi_avg_fn=get_ema_multi_avg_fn(decay), use_buffers=True)
    average.update_parameters(model)  # the first update copies the weights
    return average


def copy_average_into(model: torch.nn.Module, average: AveragedModel) -> None:
    """Load the averaged weights (and buffers) into `model`."""
    model.load_state_dict(average.module.state_dict())


@contextmanager
def weights_of(model: torch.nn.Module, average: AveragedModel | None):
    """Within the block `model` carries the averaged weights (nothing changes without an average);
    its own weights are restored on leaving, exactly."""
    if average is None:
        yield model
        return
    own = {k: v.detach().clone() for k, v in model.state_dict().items()}
    copy_average_into(model, average)
    try:
        yield model
    finally:
        model.load_state_dict(own)
