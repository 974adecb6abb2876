"""Mask3D-style transformer decoder: queries attend to per-point backbone features and predict
one class (object / no-object) and one mask over all points each.

Class index convention (used by the criterion and post-processing too): `class_logits[..., 0]`
is "object", `class_logits[..., 1]` is "no-object".
"""
from __future__ import annotations

import math
from typing import Sequence

import torch
from torch import nn

from src.geometry.point_ops import farthest_point_sample
from segmentation.scene_frame import robust_box
from src.core.device import CPU
from src.core.errors import GrabsError

OBJECT, NO_OBJECT = 0, 1
POINT_CHUNK = 262144   # points whose mask features inference makes at once (the last stage)


class FourierEncoding(nn.Module):
    """xyz (..., 3) in [0, 1] -> (..., dim): sin/cos of random Gaussian projections, then a linear map.

    The projection matrix is a fixed buffer drawn from its own seeded generator, so building the
    head neither depends on nor consumes the global RNG.
    """

    def __init__(self, dim: int, sigma: float = 1.0, seed: int = 0):
        super().__init__()
        if dim % 2:
            raise GrabsError(f"Fourier encoding width must be even, got {dim}")
        gen = torch.Generator().manual_seed(seed)
        self.register_buffer("freqs", torch.randn(3, dim // 2, generator=gen) * sigma)
        self.proj = nn.Linear(dim, dim)

    def forward(self, xyz: torch.Tensor) -> torch.Tensor:
        angles = 2 * math.pi * xyz @ self.freqs
        return self.proj(torch.cat([angles.sin(), angles.cos()], dim=-1))


class DecoderLayer(nn.Module):
    """Cross-attention (queries -> points), self-attention (queries), FFN; post-norm residuals."""

    def __init__(self, dim: int, n_heads: int, ffn_dim: int, dropout: float = 0.0):
        super().__init__()
        self.cross = nn.MultiheadAttention(dim, n_heads, dropout=dropout, batch_first=True)
        self.self_attn = nn.MultiheadAttention(dim, n_heads, dropout=dropout, batch_first=True)
        self.ffn = nn.Sequential(nn.Linear(dim, ffn_dim), nn.ReLU(), nn.Dropout(dropout), nn.Linear(ffn_dim, dim))
        self.norms = nn.ModuleList(nn.LayerNorm(dim) for _ in range(3))
        self.n_heads = n_heads

    def forward(self, q: torch.Tensor, q_pos: torch.Tensor, keys: torch.Tensor, k_pos: torch.Tensor,
                block: torch.Tensor) -> torch.Tensor:
        """q, q_pos (B, Q, H); keys, k_pos (B, M, H); block (B, Q, M) bool, True = may not attend."""
        mask = block.repeat_interleave(self.n_heads, dim=0)  # (B*nh, Q, M), batch-major as MHA expects
        out, _ = self.cross(q + q_pos, keys + k_pos, keys, attn_mask=mask, need_weights=False)
        q = self.norms[0](q + out)
        qk = q + q_pos
        out, _ = self.self_attn(qk, qk, q, need_weights=False)
        q = self.norms[1](q + out)
        return self.norms[2](q + self.ffn(q))


class Mask3DHead(nn.Module):
    """Transformer mask decoder over ragged batches of scenes.

    forward(feats, xyz) with feats a list of B tensors (N_i, feat_dim) and xyz a list of (N_i, 3)
    returns {"class_logits": (B, Q, 2), "mask_logits": [B x (Q, N_i)], "aux": [dict, ...]}; `aux`
    holds the same predictions from the queries before each decoder layer (Mask3D supervises
    every stage; left out under `torch.inference_mode`), the top-level keys are those after the last layer.

    query_init: "learned" = Q learned content + positional embeddings; "fps" = positions of Q
    farthest-point-sampled scene points, Fourier-encoded, plus learned content per query.
    max_attention_points: cross-attention sees at most this many points per scene (random subset
    in training, a seeded random or FPS subset in eval so it is deterministic); masks are still
    predicted for every point. None or 0 = all points.
    masked_attention: each query attends only to the points its previous mask covers (sigmoid > 0.5),
    or to all points where that mask is empty.
    """

    def __init__(self, feat_dim: int, hidden_dim: int = 128, n_queries: int = 50, n_heads: int = 8,
                 ffn_dim: int = 1024, n_layers: int = 1, query_init: str = "learned",
                 max_attention_points: int | None = 2048, subset_sampling: str = "random",
                 masked_attention: bool = True, dropout: float = 0.0, eval_seed: int = 0,
                 mask_position: bool = False):
        super().__init__()
        if query_init not in ("learned", "fps"):
            raise GrabsError(f"query_init must be 'learned' or 'fps', got '{query_init}'")
        if subset_sampling not in ("random", "fps"):
            raise GrabsError(f"subset_sampling must be 'random' or 'fps', got '{subset_sampling}'")
        if hidden_dim % n_heads:
            raise GrabsError(f"hidden_dim {hidden_dim} is not divisible by n_heads {n_heads}")
        self.n_queries, self.query_init = n_queries, query_init
        self.max_attention_points = max_attention_points or None
        self.subset_sampling, self.masked_attention, self.eval_seed = subset_sampling, masked_attention, eval_seed
        # mask features double as attention values: the queries read what they will be dotted with
        self.mask_feats = nn.Sequential(nn.Linear(feat_dim, hidden_dim), nn.ReLU(), nn.Linear(hidden_dim, hidden_dim))
        # our option: add a Fourier encoding of each point's position to its mask feature, so a
        # query can also select "points near here" directly (compact masks from a small backbone)
        self.mask_pos = FourierEncoding(hidden_dim, seed=1) if mask_position else None
        self.pos_enc = FourierEncoding(hidden_dim)
        self.query_feat = nn.Embedding(n_queries, hidden_dim)
        if query_init == "learned":
            self.query_pos = nn.Embedding(n_queries, hidden_dim)
        self.layers = nn.ModuleList(DecoderLayer(hidden_dim, n_heads, ffn_dim, dropout) for _ in range(n_layers))
        # prediction heads are shared by all stages so the aux losses train the same heads
        self.out_norm = nn.LayerNorm(hidden_dim)
        self.class_head = nn.Linear(hidden_dim, 2)
        self.mask_embed = nn.Sequential(nn.Linear(hidden_dim, hidden_dim), nn.ReLU(), nn.Linear(hidden_dim, hidden_dim))

    def _subset(self, xyz: torch.Tensor, near: torch.Tensor, gen: torch.Generator | None) -> torch.Tensor:
        """Indices (M,) of the points one scene's cross-attention sees: its `near` points (N,) bool
        (segmentation/scene_frame.py; all of a clean scene), or a subset of them."""
        idx = torch.arange(xyz.shape[0], device=xyz.device) if bool(near.all()) else near.nonzero()[:, 0]
        n, m = idx.shape[0], self.max_attention_points
        if m is None or n <= m:
            return idx
        if self.subset_sampling == "fps":
            return idx[farthest_point_sample(xyz[idx][None], m)[0]]
        # drawn on the CPU generator (seeded or global) then moved: the same subset on every device
        return idx[torch.randperm(n, generator=gen, device=CPU)[:m].to(xyz.device)]

    def _predict(self, q: torch.Tensor, mask_feats: Sequence[torch.Tensor]) -> dict:
        """Queries (B, Q, H) -> class logits (B, Q, 2) and per-scene mask logits (Q, N_i)."""
        q = self.out_norm(q)
        emb = self.mask_embed(q)
        return {"class_logits": self.class_head(q),
                "mask_logits": [e @ f.T for e, f in zip(emb, mask_feats)]}

    def forward(self, feats: Sequence[torch.Tensor], xyz: Sequence[torch.Tensor]) -> dict:
        if len(feats) != len(xyz) or not feats:
            raise GrabsError(f"need one xyz per feature tensor and at least one scene, got {len(feats)} and {len(xyz)}")
        for i, (f, p) in enumerate(zip(feats, xyz)):
            if f.ndim != 2 or p.shape != (f.shape[0], 3) or f.shape[0] == 0:
                raise GrabsError(f"scene {i}: features {tuple(f.shape)} and xyz {tuple(p.shape)} "
                                 "must be (N, D) and (N, 3) with N > 0")
        b, dev = len(feats), feats[0].device
        # normalise each scene to its (robust) box so the encoding does not depend on scene size/offset
        unit, near = [], []
        for p in xyz:
            inside, lo, hi = robust_box(p)
            unit.append((p - lo) / (hi - lo).clamp_min(1e-6))
            near.append(inside)
        def point_masks(i: int, rows) -> torch.Tensor:
            """Mask features (R, H) of scene i's points `rows` (an index tensor or a slice)."""
            m = self.mask_feats(feats[i][rows])
            return m if self.mask_pos is None else m + self.mask_pos(unit[i][rows])

        # Inference reads only the last stage: the earlier ones are predicted on the attended subsets
        # alone (the masks of masked attention), the last over every point in chunks, and no `aux` is returned.
        inference = torch.is_inference_mode_enabled()
        gen = None if self.training else torch.Generator().manual_seed(self.eval_seed)
        subsets = [self._subset(p, n, gen) for p, n in zip(xyz, near)]
        mask_feats = None if inference else [point_masks(i, slice(None)) for i in range(b)]
        on_subsets = [point_masks(i, s) if inference else mask_feats[i][s] for i, s in enumerate(subsets)]
        m = max(len(s) for s in subsets)
        keys = feats[0].new_zeros(b, m, on_subsets[0].shape[1])
        k_pos = torch.zeros_like(keys)
        pad = torch.ones(b, m, dtype=torch.bool, device=dev)  # True = padding slot
        for i, s in enumerate(subsets):
            keys[i, :len(s)] = on_subsets[i]
            k_pos[i, :len(s)] = self.pos_enc(unit[i][s])
            pad[i, :len(s)] = False

        q = self.query_feat.weight.unsqueeze(0).expand(b, -1, -1)  # (B, Q, H)
        if self.query_init == "learned":
            q_pos = self.query_pos.weight.unsqueeze(0).expand(b, -1, -1)
        else:
            q_pos = torch.stack([self.pos_enc(u[n][farthest_point_sample(u[n][None], self.n_queries)[0]])
                                 for u, n in zip(unit, near)])

        stages = [self._predict(q, on_subsets if inference else mask_feats)]
        for layer in self.layers:
            block = pad.unsqueeze(1).expand(b, self.n_queries, m).clone()  # (B, Q, M)
            if self.masked_attention:
                for i, s in enumerate(subsets):
                    logits = stages[-1]["mask_logits"][i].detach()
                    off = (logits if inference else logits[:, s]) <= 0.0  # sigmoid <= 0.5
                    off[off.all(dim=1)] = False  # an empty mask would leave nothing to attend to
                    block[i, :, :len(s)] = off
            q = layer(q, q_pos, keys, k_pos, block)
            if not inference or layer is not self.layers[-1]:
                stages.append(self._predict(q, on_subsets if inference else mask_feats))
        if inference:
            return self._predict_every_point(q, point_masks, [f.shape[0] for f in feats])
        out = stages[-1]
        out["aux"] = stages[:-1]
        return out

    def _predict_every_point(self, q: torch.Tensor, point_masks, sizes: list[int]) -> dict:
        """`_predict` over every point of each scene, its mask features made `POINT_CHUNK` points at a
        time: memory stays that of the (Q, N_i) logits on scans of millions of points."""
        q = self.out_norm(q)
        emb = self.mask_embed(q)
        logits = [torch.cat([e @ point_masks(i, slice(start, start + POINT_CHUNK)).T for start in range(0, n, POINT_CHUNK)],
                            dim=1) for i, (e, n) in enumerate(zip(emb, sizes))]
        return {"class_logits": self.class_head(q), "mask_logits": logits}
