"""The agents' blocks of a scene, and the few numbers a rollout carries to rebuild them.

A block is the holdable scene points within `radius` (xy) of its agent's anchor; holdable are the
points that neither `floor_margin` nor the structure planes leave out (envs/structure.py). The env
writes what makes the blocks into every observation, under "blocks" (the same on every step of a
visit, a few numbers per agent):
    anchor          (A, 2)    float32  the block's anchor (x, y)
    radius          (A,)      float64  the block radius
    floor           (A,)      float64  the scene's lowest z
    max_height      (A,)      float64  the containers' height cap above the floor (NaN: none)
    floor_margin    (A,)      float64  points within this height of the floor are not held (NaN: off)
    planes          (A, P, 4) float64  the structure planes (normal, offset), P = max_planes (NaN rows: none)
    plane_distance  (A,)      float64  points within this of a plane are not held (NaN: off)
`read_blocks` rebuilds every block from them and the scene's points with the functions the env
built them with, so a rollout's masks are expanded without the env that made it.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import torch
from tensordict import TensorDictBase
from torchrl.data import Composite, Unbounded

from envs.container_geometry import block_members
from envs.structure import plane_mask


def holdable_points(xyz: torch.Tensor, floor: float, floor_margin: float | None,
                    structure: np.ndarray | None) -> torch.Tensor:
    """xyz (N, 3), `structure` (N,) bool (the planes' points) or None -> (N,) bool: the points a container may hold."""
    holdable = torch.ones(len(xyz), dtype=torch.bool)
    if floor_margin is not None:
        holdable &= xyz[:, 2] - floor > floor_margin
    if structure is not None:
        holdable &= torch.from_numpy(~structure)
    return holdable


def scene_blocks(xyz: torch.Tensor, holdable: torch.Tensor, anchors: torch.Tensor,
                 radius: float) -> tuple[torch.Tensor, torch.Tensor]:
    """xyz (N, 3), holdable (N,) bool, anchors (A, 2) -> each block's scene indices (A, Nb) long
    (padding 0) and their validity (A, Nb) bool."""
    members = torch.nonzero(holdable).flatten()
    local, valid = block_members(xyz[members, :2], anchors, radius)
    return members[local], valid


def blocks_spec(n_agents: int, n_planes: int) -> Composite:
    """The "blocks" observation entry of `n_agents` agents with room for `n_planes` planes."""
    a, f64 = n_agents, torch.float64
    return Composite(anchor=Unbounded((a, 2), dtype=torch.float32), radius=Unbounded((a,), dtype=f64),
                     floor=Unbounded((a,), dtype=f64), max_height=Unbounded((a,), dtype=f64),
                     floor_margin=Unbounded((a,), dtype=f64), planes=Unbounded((a, n_planes, 4), dtype=f64),
                     plane_distance=Unbounded((a,), dtype=f64), shape=(a,))


def blocks_entry(anchors: torch.Tensor, radius: float, floor: float, max_height: float | None,
                 floor_margin: float | None, planes: np.ndarray | None, n_planes: int,
                 plane_distance: float | None) -> dict[str, torch.Tensor]:
    """The "blocks" entry (batch [A]) of one scene; `planes` (P, 4), P <= n_planes, or None."""
    a = len(anchors)
    rows = torch.full((n_planes, 4), math.nan, dtype=torch.float64)
    if planes is not None:
        rows[: len(planes)] = torch.from_numpy(planes)
    value = lambda x: torch.full((a,), math.nan if x is None else x, dtype=torch.float64)  # noqa: E731
    return {"anchor": anchors.clone(), "radius": value(radius), "floor": value(floor), "max_height": value(max_height),
            "floor_margin": value(floor_margin), "planes": rows.expand(a, n_planes, 4).clone(),
            "plane_distance": value(plane_distance)}


@dataclass
class Blocks:
    """Every agent's block: scene indices (A, Nb) long, valid (A, Nb) bool, and the containers' floor and cap."""
    index: torch.Tensor
    valid: torch.Tensor
    floor: float
    max_height: float | None


def read_blocks(blocks: TensorDictBase, points: np.ndarray) -> Blocks:
    """The "blocks" entry of one observation (batch [A]) and the scene's points (N, 3) -> the blocks."""
    number = lambda key: float(blocks[key][0])                       # noqa: E731 (the same for every agent)
    maybe = lambda key: None if math.isnan(number(key)) else number(key)   # noqa: E731
    xyz = torch.from_numpy(points)
    structure = None
    if maybe("plane_distance") is not None:
        planes = blocks["planes"][0].numpy()
        structure = plane_mask(points, planes[np.isfinite(planes).all(axis=1)], number("plane_distance"))
    holdable = holdable_points(xyz, number("floor"), maybe("floor_margin"), structure)
    index, valid = scene_blocks(xyz, holdable, blocks["anchor"].contiguous(), number("radius"))
    return Blocks(index, valid, number("floor"), maybe("max_height"))
