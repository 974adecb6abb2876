"""`prior=oracle`: the priors-service interface answered from ground-truth instances.

For diagnostics only — it measures the discovery agent and the segmentation branch in isolation
from the prior's quality, and is never used for the method's results. A container is positive
when its majority object instance has at least `min_points` points in it and at least
`coverage` of that instance's points in the scene lie inside the container, and that instance
holds at least `purity` of the container's object (non-background) points — one object, as the
real prior's test asks (two objects together fail it); the candidate mask
is that instance's points. With the scene's points registered and the containers' `states`
(C_x, C_y, C_d) given, coverage is measured on the whole scene (the fraction of the instance's
points inside the cylinder), so sampled containers (more points than K slots) are judged right;
otherwise it is counted on the given points. chamfer is reported as 1 - coverage (0 = the whole object inside),
score = 10 - chamfer, like the real service's.
"""
from __future__ import annotations

import numpy as np

from priors.service import MASK_SCORE_OFFSET, ContainerScores


class OraclePrior:
    def __init__(self, coverage: float = 0.9, min_points: int = 50, purity: float = 0.0):
        self.coverage, self.min_points, self.purity = float(coverage), int(min_points), float(purity)
        self._instances: dict[str, np.ndarray] = {}
        self._points: dict[str, np.ndarray] = {}

    def register(self, scene_id: str, instance: np.ndarray, points: np.ndarray | None = None) -> None:
        """Ground-truth instance ids (N,) of a scene (0 = background) [and its points (N, 3)]."""
        self._instances[scene_id] = np.asarray(instance)
        if points is not None:
            self._points[scene_id] = np.asarray(points, dtype=np.float32)

    def _inside_fraction(self, scene_id: str, best: int, state) -> float:
        xy = self._points[scene_id][self._instances[scene_id] == best, :2]
        return float(((((xy - np.asarray(state[:2], np.float32)) ** 2).sum(1)) < float(state[2]) ** 2).mean())

    def score(self, points, valid, scene_id=None, states=None, superpoints=None, point_index=None) -> ContainerScores:
        """As `PriorService.score`, plus `point_index` (B, K): each point's index in the scene."""
        valid = np.asarray(valid, dtype=bool)
        b, k = valid.shape
        out = ContainerScores.negative(b, k)
        if scene_id not in self._instances or point_index is None:
            raise ValueError("the oracle needs a registered scene_id and the points' scene indices (point_index)")
        inst = self._instances[scene_id]
        sizes = np.bincount(inst[inst > 0], minlength=int(inst.max()) + 1)
        point_index = np.asarray(point_index)
        finite = np.isfinite(np.asarray(points, dtype=np.float64)).all(-1)
        for i in range(b):
            if (valid[i] & ~finite[i]).any():
                continue
            labels = inst[point_index[i][valid[i]]]
            labels = labels[labels > 0]
            if len(labels) < self.min_points:
                continue
            counts = np.bincount(labels)
            best = int(counts.argmax())
            if counts[best] < self.min_points:
                continue
            out.mask[i] = valid[i] & (inst[np.where(valid[i], point_index[i], 0)] == best)
            if scene_id in self._points and states is not None:
                cover = self._inside_fraction(scene_id, best, states[i])
            else:
                cover = counts[best] / sizes[best]
            out.chamfer[i] = 1.0 - cover
            if cover >= self.coverage and counts[best] >= self.purity * len(labels):
                out.positive[i], out.score[i] = True, MASK_SCORE_OFFSET - (1.0 - cover)
        return out
