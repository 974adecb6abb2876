"""What every learned actor-critic shares: leading-dim handling, the trunk and the three heads.

A subclass only says how a container's points become one vector (`pool`). The trunk is an MLP
over concat(pooled, container (C_x, C_y, C_d)); heads give move logits (5), size logits (3) and
the state value (1). Actor and critic call the same trunk, so the backbone and trunk are shared.
"""
from __future__ import annotations

import torch
from torch import nn

from policies.scene_encoder import SceneEncoder

N_MOVE = 5  # pause, +x, -x, +y, -y
N_SIZE = 3  # keep, reduce, enlarge


def mlp(widths: list[int], last_relu: bool = True) -> nn.Sequential:
    """Linear layers widths[0] -> ... -> widths[-1], ReLU between (and after if last_relu)."""
    layers: list[nn.Module] = []
    for i, (a, b) in enumerate(zip(widths[:-1], widths[1:])):
        layers.append(nn.Linear(a, b))
        if last_relu or i < len(widths) - 2:
            layers.append(nn.ReLU())
    return nn.Sequential(*layers)


class ActorCritic(nn.Module):
    """Base class. Subclasses set `pooled_dim` and implement `pool`.

    Observations (any leading dims `...`): points (..., K, 3) container-relative xyz,
    valid (..., K) bool, point_index (..., K) int64 into the scene, container (..., 3).
    """

    pooled_dim: int

    def __init__(self, encoder: SceneEncoder, feature_dim: int) -> None:
        super().__init__()
        self.encoder = encoder
        self.project = nn.Linear(encoder.out_dim, feature_dim)  # backbone features -> feature_dim

    def _build_heads(self, trunk_hidden: int) -> None:
        """Trunk MLP (pooled_dim + 3 -> trunk_hidden -> trunk_hidden) and the three heads."""
        self.trunk = mlp([self.pooled_dim + 3, trunk_hidden, trunk_hidden])
        self.move_head = nn.Linear(trunk_hidden, N_MOVE)
        self.size_head = nn.Linear(trunk_hidden, N_SIZE)
        self.value_head = nn.Linear(trunk_hidden, 1)
        for head in (self.move_head, self.size_head):  # start near the uniform policy
            nn.init.normal_(head.weight, std=0.01)
            nn.init.zeros_(head.bias)

    def pool(self, feats: torch.Tensor, xyz: torch.Tensor, valid: torch.Tensor) -> torch.Tensor:
        """feats (B, K, feature_dim), xyz (B, K, 3), valid (B, K) -> (B, pooled_dim).

        Must not depend on the values at invalid slots.
        """
        raise NotImplementedError

    def hidden(self, points: torch.Tensor, valid: torch.Tensor, point_index: torch.Tensor,
               container: torch.Tensor) -> torch.Tensor:
        """Observations with leading dims `...` -> trunk output (..., trunk_hidden)."""
        lead, k = container.shape[:-1], valid.shape[-1]
        xyz = points.reshape(-1, k, 3)                                   # (B, K, 3)
        mask = valid.reshape(-1, k).bool()                               # (B, K)
        feats = self.project(self.encoder(point_index.reshape(-1, k)))  # (B, K, feature_dim)
        pooled = self.pool(feats, xyz, mask)                             # (B, pooled_dim)
        h = self.trunk(torch.cat([pooled, container.reshape(-1, 3).to(pooled.dtype)], dim=-1))
        return h.reshape(*lead, h.shape[-1])

    def policy(self, points, valid, point_index, container) -> tuple[torch.Tensor, torch.Tensor]:
        """-> move logits (..., 5), size logits (..., 3)."""
        h = self.hidden(points, valid, point_index, container)
        return self.move_head(h), self.size_head(h)

    def value(self, points, valid, point_index, container) -> torch.Tensor:
        """-> state value (..., 1)."""
        return self.value_head(self.hidden(points, valid, point_index, container))
