"""Geometry of the cylinder containers: blocks, membership, point sampling, mask expansion.

A container is a vertical cylinder (C_x, C_y, C_d = radius) over the scene's floor, capped at
`max_height` above the lowest scene point. Each agent lives in a block: the scene points within
`block_radius` (xy) of its anchor, the anchors being farthest points of the scene's xy. Written
by hand: no installed library has cylinder crops over padded batches.
"""
from __future__ import annotations

import numpy as np
import torch

from src.geometry.point_ops import farthest_point_sample


def block_anchors(xy: torch.Tensor, n_agents: int) -> torch.Tensor:
    """Farthest-point anchors (A, 2) of scene xy (N, 2); repeats when N < A."""
    xyz = torch.cat([xy, torch.zeros_like(xy[:, :1])], dim=1).unsqueeze(0)
    return xy[farthest_point_sample(xyz, n_agents)[0]]


def block_members(xy: torch.Tensor, anchors: torch.Tensor, block_radius: float) -> tuple[torch.Tensor, torch.Tensor]:
    """Scene indices of each block, padded: (A, Nb) long and valid (A, Nb) bool."""
    inside = torch.cdist(anchors, xy) <= block_radius                       # (A, N)
    counts = inside.sum(1)
    nb = max(int(counts.max()), 1)
    # stable sort puts members first, in scene order
    order = torch.sort((~inside).to(torch.int8), dim=1, stable=True).indices[:, :nb]
    valid = torch.arange(nb).unsqueeze(0) < counts.unsqueeze(1)
    return torch.where(valid, order, torch.zeros((), dtype=torch.long)), valid


def in_container(block_xyz: torch.Tensor, block_valid: torch.Tensor, state: torch.Tensor,
                 floor: float, max_height: float | None) -> torch.Tensor:
    """Which block points (A, Nb, 3) lie in containers state (A, 3) = (C_x, C_y, C_d): (A, Nb) bool.
    Heights above the floor: at most `max_height`. (Points a container may not hold, e.g. the
    floor with the env's `floor_margin`, are not block members at all.)"""
    d2 = ((block_xyz[..., :2] - state[:, None, :2]) ** 2).sum(-1)
    inside = block_valid & (d2 < state[:, 2:3] ** 2)
    if max_height is not None:
        inside &= block_xyz[..., 2] - floor <= max_height
    return inside


def sample_slots(inside: torch.Tensor, k: int, generator: torch.Generator) -> tuple[torch.Tensor, torch.Tensor]:
    """K of each row's inside points, uniformly without replacement: slot -> block column (A, K), valid (A, K).

    Random keys for inside points, -1 elsewhere; the K largest keys are a uniform sample."""
    keys = torch.rand(inside.shape, generator=generator).masked_fill(~inside, -1.0)
    if keys.shape[1] < k:
        keys = torch.cat([keys, torch.full((keys.shape[0], k - keys.shape[1]), -1.0)], dim=1)
    top, cols = keys.topk(k, dim=1)
    valid = top >= 0
    return torch.where(valid, cols, torch.zeros((), dtype=torch.long)), valid


def container_slots(xyz: torch.Tensor, block_index: torch.Tensor, block_valid: torch.Tensor, state: torch.Tensor,
                    floor: float, max_height: float | None, k: int, generator: torch.Generator
                    ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """What an agent sees: K points of each container, sampled from its block.

    xyz (N, 3) scene points; block_index / block_valid (A, Nb) each block's scene indices; state
    (A, 3) containers -> points (A, K, 3) relative to (C_x, C_y, floor) (zeros at padding), valid
    (A, K), scene index (A, K) (0 at padding)."""
    inside = in_container(xyz[block_index], block_valid, state, floor, max_height)
    cols, valid = sample_slots(inside, k, generator)
    index = torch.where(valid, torch.gather(block_index, 1, cols), torch.zeros((), dtype=torch.long))
    origin = torch.cat([state[:, :2], torch.full((len(state), 1), floor)], 1).unsqueeze(1)
    points = torch.where(valid.unsqueeze(-1), xyz[index] - origin, torch.zeros(()))
    return points, valid, index


def expand_mask(scene_xyz: np.ndarray, block_index: np.ndarray, state: np.ndarray, floor: float,
                max_height: float | None, slot_index: np.ndarray, slot_mask: np.ndarray) -> np.ndarray:
    """A candidate mask over K sampled slots -> scene point indices (M,) of the whole container.

    Every block point (block_index (Nb,) scene indices) inside the container state (3,) takes the
    label of its nearest sampled slot: the identity when the container held at most K points.
    slot_index (K',) scene indices of the valid slots, slot_mask (K',) bool over them."""
    from scipy.spatial import cKDTree

    if not slot_mask.any():
        return np.zeros(0, dtype=np.int64)
    xyz = scene_xyz[block_index]
    inside = ((xyz[:, :2] - state[None, :2]) ** 2).sum(1) < state[2] ** 2
    if max_height is not None:
        inside &= xyz[:, 2] - floor <= max_height
    members = block_index[inside]
    _, nearest = cKDTree(scene_xyz[slot_index]).query(scene_xyz[members], k=1)
    return np.sort(members[slot_mask[nearest]]).astype(np.int64)
