"""An EFEM-style search (paper baseline "EFEM"): the frozen prior alone, no training.

Seeds are farthest points of the scene's xy; each seed's cylinder starts at `init_radius` and is
refined `iterations` times: the prior's candidate (its SDF inliers, after the service's
re-weighting rounds) re-centres the cylinder on itself and sets its radius to the candidate's
xy extent times `margin`. Every positive verdict along the way is a proposal (score 10 -
Chamfer); proposals are merged per scene as pseudo masks are.
"""
from __future__ import annotations

import numpy as np
import torch

from envs.container_geometry import block_anchors
from src.baselines.containers import merged_masks, score_cylinders
from src.data.scene import Scene
from src.core.seeding import derive_seed


class EFEMSearch:
    def __init__(self, service, cfg, n_points: int, max_height: float | None, min_radius: float = 0.15,
                 max_radius: float = 1.5, merge_iou: float = 0.5, containment: float = 0.8, seed: int = 0):
        self.service, self.cfg, self.k, self.max_height = service, cfg, int(n_points), max_height
        self.min_radius, self.max_radius = float(min_radius), float(max_radius)
        self.merge = (float(merge_iou), float(containment))
        self.seed = int(seed)

    def refine(self, scene: Scene, indices: np.ndarray, state: np.ndarray) -> np.ndarray:
        """The next cylinder (3,) around a candidate's points (scene indices)."""
        if len(indices) == 0:
            return state
        xy = scene.points[indices, :2]
        centre = xy.mean(0)
        radius = float(np.linalg.norm(xy - centre, axis=1).max()) * float(self.cfg.margin)
        return np.array([*centre, np.clip(radius, self.min_radius, self.max_radius)], np.float32)

    def __call__(self, scene: Scene) -> tuple[np.ndarray, np.ndarray]:
        gen = torch.Generator().manual_seed(derive_seed(self.seed, "efem", scene.scene_id))
        anchors = block_anchors(torch.from_numpy(scene.points[:, :2]), int(self.cfg.n_seeds)).numpy()
        states = np.c_[anchors, np.full(len(anchors), float(self.cfg.init_radius))].astype(np.float32)
        found = []
        for _ in range(int(self.cfg.iterations)):
            results = score_cylinders(self.service, scene, states, self.k, gen, self.max_height)
            found += [(idx, score) for idx, score, positive in results if positive]
            states = np.stack([self.refine(scene, idx, st) for (idx, _, _), st in zip(results, states)])
        return merged_masks(found, scene.num_points, *self.merge)
