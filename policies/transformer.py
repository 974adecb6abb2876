"""TransformerActorCritic: the paper's f_pol, a Mask3D-like query decoder over container points.

memory = LN(project(backbone feats) + posenc(xyz)), zeroed at invalid slots   (B, K, D)
queries (Q, D) learned; per layer (pre-norm, residual):
    cross-attention to the valid memory slots -> self-attention -> FFN
flatten (B, Q*D) -> trunk over concat(., container) -> heads (see `policies.heads`).
"""
from __future__ import annotations

import math

import torch
from torch import nn

from policies.heads import ActorCritic, mlp
from policies.scene_encoder import SceneEncoder
from src.core.errors import GrabsError


class Attention(nn.Module):
    """Multi-head attention; mask (B, K) True where a key may be attended to."""

    def __init__(self, dim: int, n_heads: int) -> None:
        super().__init__()
        if dim % n_heads:
            raise GrabsError(f"policy.feature_dim ({dim}) must be divisible by policy.n_heads ({n_heads})")
        self.n_heads = n_heads
        self.q, self.k, self.v, self.out = (nn.Linear(dim, dim) for _ in range(4))

    def forward(self, query: torch.Tensor, memory: torch.Tensor, mask: torch.Tensor | None = None) -> torch.Tensor:
        """query (B, Q, D), memory (B, K, D) -> (B, Q, D)."""
        b, nq, d = query.shape
        nk, h = memory.shape[1], self.n_heads
        q = self.q(query).reshape(b, nq, h, d // h).transpose(1, 2)   # (B, H, Q, d/H)
        k = self.k(memory).reshape(b, nk, h, d // h).transpose(1, 2)  # (B, H, K, d/H)
        v = self.v(memory).reshape(b, nk, h, d // h).transpose(1, 2)  # (B, H, K, d/H)
        att = q @ k.transpose(-2, -1) / math.sqrt(d // h)             # (B, H, Q, K)
        if mask is not None:
            att = att.masked_fill(~mask[:, None, None, :], float("-inf"))
        out = att.softmax(dim=-1) @ v                                 # (B, H, Q, d/H)
        return self.out(out.transpose(1, 2).reshape(b, nq, d))


class DecoderLayer(nn.Module):
    """Cross-attention -> self-attention -> FFN, each pre-norm with a residual."""

    def __init__(self, dim: int, n_heads: int, ffn_dim: int) -> None:
        super().__init__()
        self.norm_cross, self.cross = nn.LayerNorm(dim), Attention(dim, n_heads)
        self.norm_self, self.self_attn = nn.LayerNorm(dim), Attention(dim, n_heads)
        self.norm_ffn, self.ffn = nn.LayerNorm(dim), mlp([dim, ffn_dim, dim], last_relu=False)

    def forward(self, q: torch.Tensor, memory: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
        """q (B, Q, D), memory (B, K, D), mask (B, K) -> (B, Q, D)."""
        q = q + self.cross(self.norm_cross(q), memory, mask)
        h = self.norm_self(q)
        q = q + self.self_attn(h, h)
        return q + self.ffn(self.norm_ffn(q))


class TransformerActorCritic(ActorCritic):
    """f_pol with `n_queries` learned queries of width `feature_dim` and `n_layers` decoder layers."""

    def __init__(self, encoder: SceneEncoder, feature_dim: int = 128, n_queries: int = 32, n_heads: int = 8,
                 ffn_dim: int = 256, n_layers: int = 1, trunk_hidden: int = 256) -> None:
        super().__init__(encoder, feature_dim)
        if min(feature_dim, n_queries, n_heads, ffn_dim, n_layers, trunk_hidden) < 1:
            raise GrabsError("transformer policy sizes (feature_dim, n_queries, n_heads, ffn_dim, n_layers, "
                             "trunk_hidden) must all be >= 1")
        self.posenc = mlp([3, feature_dim, feature_dim], last_relu=False)
        self.memory_norm = nn.LayerNorm(feature_dim)
        self.queries = nn.Parameter(torch.randn(n_queries, feature_dim) * 0.02)
        self.layers = nn.ModuleList([DecoderLayer(feature_dim, n_heads, ffn_dim) for _ in range(n_layers)])
        self.out_norm = nn.LayerNorm(feature_dim)
        self.pooled_dim = n_queries * feature_dim
        self._build_heads(trunk_hidden)

    def pool(self, feats: torch.Tensor, xyz: torch.Tensor, valid: torch.Tensor) -> torch.Tensor:
        """feats (B, K, D), xyz (B, K, 3), valid (B, K) -> (B, Q*D)."""
        memory = self.memory_norm(feats + self.posenc(xyz))
        memory = memory * valid.unsqueeze(-1).to(memory.dtype)  # invalid slots carry nothing
        # A container with no valid point attends uniformly to its (all-zero) slots, not to NaN.
        mask = valid | ~valid.any(dim=-1, keepdim=True)
        q = self.queries.expand(feats.shape[0], -1, -1)          # (B, Q, D)
        for layer in self.layers:
            q = layer(q, memory, mask)
        return self.out_norm(q).flatten(1)
