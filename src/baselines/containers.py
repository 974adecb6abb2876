"""Score arbitrary cylinders of one scene with the priors service (no agent): shared by the
EFEM-style search and the random-container ablation.
"""
from __future__ import annotations

import numpy as np
import torch

from envs.container_geometry import container_slots, expand_mask
from src.data.scene import Scene


def score_cylinders(service, scene: Scene, states: np.ndarray, k: int, generator: torch.Generator,
                    max_height: float | None = None) -> list[tuple[np.ndarray, float, bool]]:
    """states (S, 3) = (C_x, C_y, C_d) -> per cylinder (candidate scene indices (M,), score, positive).

    The cylinder's points are sampled to K slots as in the environment; the candidate mask is
    expanded back to all its points (nearest slot)."""
    if len(states) == 0:
        return []
    if hasattr(service, "register"):
        service.register(scene.scene_id, scene.instance, scene.points)   # the oracle (diagnostics only)
    xyz = torch.from_numpy(scene.points)
    floor = float(xyz[:, 2].min())
    st = torch.as_tensor(states, dtype=torch.float32)
    s = len(st)
    everything = torch.arange(len(xyz)).expand(s, -1)                 # the whole scene is every cylinder's block
    points, valid, index = container_slots(xyz, everything, torch.ones(s, len(xyz), dtype=torch.bool), st, floor,
                                           max_height, k, generator)
    result = service.score(points, valid, scene_id=scene.scene_id, states=st.numpy(), point_index=index.numpy())
    out, all_points = [], np.arange(scene.num_points)
    for i in range(s):
        v = valid[i].numpy()
        idx = expand_mask(scene.points, all_points, st[i].numpy(), floor, max_height, index[i].numpy()[v],
                          np.asarray(result.mask[i])[v])
        out.append((idx, float(result.score[i]), bool(result.positive[i])))
    return out


def merged_masks(found: list[tuple[np.ndarray, float]], n_points: int, merge_iou: float = 0.5,
                 containment: float = 0.8, min_hits: int = 1) -> tuple[np.ndarray, np.ndarray]:
    """Positive (indices, score) pairs of one scene merged as the pseudo-mask store does -> (masks (K, N), scores (K,)),
    keeping the masks found at least `min_hits` times."""
    from src.masks.store import merge_mask

    masks, scores, hits = np.zeros((0, n_points), bool), np.zeros(0, np.float32), np.zeros(0, np.int32)
    for indices, score in found:
        m = np.zeros(n_points, bool)
        m[indices] = True
        masks, scores, hits, _ = merge_mask(masks, scores, hits, m, score, merge_iou, containment)
    found_enough = hits >= min_hits
    return masks[found_enough], scores[found_enough]
