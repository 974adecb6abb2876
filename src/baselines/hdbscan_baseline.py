"""HDBSCAN on the scene's points (scikit-learn): the paper's clustering baseline.

Every cluster is an instance proposal; clusters holding more than `max_fraction` of the scene
(the floor and walls, which connect everything) are dropped. Score = the mean HDBSCAN
membership probability of the cluster's points.
"""
from __future__ import annotations

import numpy as np
from sklearn.cluster import HDBSCAN

from src.data.scene import Scene


def hdbscan_masks(points: np.ndarray, min_cluster_size: int = 100, min_samples: int = 10,
                  max_fraction: float = 0.3) -> tuple[np.ndarray, np.ndarray]:
    """points (N, 3) -> masks (K, N) bool, scores (K,) float32."""
    hdb = HDBSCAN(min_cluster_size=int(min_cluster_size), min_samples=int(min_samples), copy=True).fit(points)
    labels, prob = hdb.labels_, hdb.probabilities_
    ids = [i for i in np.unique(labels[labels >= 0]) if (labels == i).mean() <= max_fraction]
    masks = np.stack([labels == i for i in ids]) if ids else np.zeros((0, len(points)), bool)
    scores = np.array([prob[m].mean() for m in masks], np.float32)
    return masks, scores


class HDBSCANBaseline:
    def __init__(self, cfg):
        self.cfg = cfg

    def __call__(self, scene: Scene) -> tuple[np.ndarray, np.ndarray]:
        c = self.cfg
        return hdbscan_masks(scene.points, c.min_cluster_size, c.min_samples, c.max_fraction)
