"""Uniform random actions (paper ablation (3)): no parameters, nothing is trained.

`RandomPolicy` returns all-zero logits, so the same `ProbabilisticActor` wrapping as the learned
policies samples uniformly and writes the same keys (log-probs log 1/5 and log 1/3).
`ZeroCritic` returns a value of 0 so collection and GAE run unchanged (the advantage becomes the
discounted return); there is nothing for PPO to update.
"""
from __future__ import annotations

import torch
from torch import nn

from policies.heads import N_MOVE, N_SIZE


class RandomPolicy(nn.Module):
    """container (..., 3) -> zero move logits (..., 5), zero size logits (..., 3)."""

    def forward(self, container: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        lead = container.shape[:-1]
        return container.new_zeros(*lead, N_MOVE), container.new_zeros(*lead, N_SIZE)


class ZeroCritic(nn.Module):
    """container (..., 3) -> state value 0 (..., 1)."""

    def forward(self, container: torch.Tensor) -> torch.Tensor:
        return container.new_zeros(*container.shape[:-1], 1)
