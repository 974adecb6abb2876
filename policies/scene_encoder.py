"""SceneEncoder: the shared backbone f_bone run on one scene, rows gathered per container slot.

The policy sees a container as K point slots whose `point_index` (..., K) points into the current
scene. The encoder runs the backbone on the whole scene (the sparse U-Net needs the scene's
context) and gathers the rows the policy asks for.

Gradients: while grad is enabled every call runs the backbone again, so the PPO loss trains it
(paper eq. 1) — unless `share_grad_pass=True`: then calls between two parameter updates share
one backbone pass and its graph (the actor's and the critic's forward of one PPO minibatch),
which is only right when every such group of calls is followed by one backward and one step. Under `torch.no_grad()` (collection, GAE) the scene's features are cached and
reused until `set_scene`, `invalidate`, or any backbone parameter changes (in-place updates by
an optimiser bump the tensors' version counters, which are part of the cache key).
"""
from __future__ import annotations

import torch
from torch import nn

from src.core.errors import GrabsError


class SceneEncoder(nn.Module):
    """Wraps a backbone `forward(list[(N, 3)]) -> list[(N, out_dim)]` (e.g. `SparseUNet`).

    All rows of every batch passed to `forward` must refer to the scene last given to `set_scene`.
    """

    def __init__(self, backbone: nn.Module, share_grad_pass: bool = False) -> None:
        super().__init__()
        self.backbone, self.share_grad_pass = backbone, bool(share_grad_pass)
        self._grad_cache: tuple | None = None
        self.out_dim = int(backbone.out_dim)
        self._scene: torch.Tensor | None = None
        self._cache: torch.Tensor | None = None
        self._cache_key: tuple | None = None

    def set_scene(self, points: torch.Tensor) -> None:
        """Store the current scene (N, 3) float (z-up, metres) and drop cached features."""
        if not isinstance(points, torch.Tensor) or points.ndim != 2 or points.shape[-1] != 3:
            shape = tuple(points.shape) if isinstance(points, torch.Tensor) else type(points).__name__
            raise GrabsError(f"SceneEncoder.set_scene expects points of shape (N, 3), got {shape}")
        if points.shape[0] == 0:
            raise GrabsError("SceneEncoder.set_scene got an empty scene")
        ref = next(self.backbone.parameters(), None)
        device = ref.device if ref is not None else points.device
        self._scene = points.detach().to(device=device, dtype=torch.float32)
        self.invalidate()

    @property
    def scene(self) -> torch.Tensor | None:
        """The stored scene (N, 3), or None."""
        return self._scene

    def invalidate(self) -> None:
        """Forget cached features (the next call runs the backbone again)."""
        self._cache, self._cache_key, self._grad_cache = None, None, None

    def _param_key(self) -> tuple:
        return tuple((id(t), t._version) for t in (*self.backbone.parameters(), *self.backbone.buffers()))

    def scene_features(self) -> torch.Tensor:
        """Backbone features of the stored scene (N, out_dim); cached under no_grad."""
        if self._scene is None:
            raise GrabsError("SceneEncoder has no scene: call set_scene(points) before running the policy")
        key = self._param_key()
        if torch.is_grad_enabled():
            if not self.share_grad_pass:
                return self.backbone([self._scene])[0]
            if self._grad_cache is None or self._grad_cache[0] != key:
                self._grad_cache = (key, self.backbone([self._scene])[0])
            return self._grad_cache[1]
        if self._cache is None or self._cache_key != key:
            self._cache = self.backbone([self._scene])[0]
            self._cache_key = key
        return self._cache

    def forward(self, point_index: torch.Tensor) -> torch.Tensor:
        """point_index (..., K) int64 into the scene -> features (..., K, out_dim)."""
        if point_index.dtype not in (torch.int64, torch.int32):
            raise GrabsError(f"point_index must be an integer tensor, got {point_index.dtype}")
        return self.scene_features()[point_index.long()]
