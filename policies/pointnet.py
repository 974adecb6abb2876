"""PointNetActorCritic (paper ablation): shared per-point MLP, masked max-pool, trunk, heads.

per point: MLP(concat(project(backbone feats), xyz))   (B, K, point_mlp[-1])
max over the valid slots (0 for a container with none)  (B, point_mlp[-1])
"""
from __future__ import annotations

import torch

from policies.heads import ActorCritic, mlp
from policies.scene_encoder import SceneEncoder
from src.core.errors import GrabsError


class PointNetActorCritic(ActorCritic):
    """PointNet over the container points; `point_mlp` lists the per-point layer widths."""

    def __init__(self, encoder: SceneEncoder, feature_dim: int = 128, point_mlp: tuple[int, ...] = (128, 256),
                 trunk_hidden: int = 256) -> None:
        super().__init__(encoder, feature_dim)
        widths = [int(w) for w in point_mlp]
        if not widths or min(widths) < 1 or feature_dim < 1 or trunk_hidden < 1:
            raise GrabsError(f"pointnet policy needs positive sizes, got point_mlp={list(point_mlp)}, "
                             f"feature_dim={feature_dim}, trunk_hidden={trunk_hidden}")
        self.point_mlp = mlp([feature_dim + 3, *widths])
        self.pooled_dim = widths[-1]
        self._build_heads(trunk_hidden)

    def pool(self, feats: torch.Tensor, xyz: torch.Tensor, valid: torch.Tensor) -> torch.Tensor:
        """feats (B, K, D), xyz (B, K, 3), valid (B, K) -> (B, point_mlp[-1])."""
        per_point = self.point_mlp(torch.cat([feats, xyz.to(feats.dtype)], dim=-1))  # (B, K, C)
        per_point = per_point.masked_fill(~valid.unsqueeze(-1), float("-inf"))
        pooled = per_point.max(dim=1).values                                        # (B, C)
        return torch.where(valid.any(dim=1, keepdim=True), pooled, torch.zeros_like(pooled))
