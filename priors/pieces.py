"""Connected pieces of a candidate's points: our option `rl.reward.split` (off in the paper).

A single object's surface, sampled as a scan samples it, is one connected piece at a few point
spacings; the points of two objects standing apart fall into two. The check measures the gap in
units of the candidate's own median nearest-neighbour spacing, so it needs no scale of the scene
and holds for the env's subsampled container slots as for full-resolution masks. Objects that
touch stay one piece (the check cannot split them and does not try). scipy's k-d tree and
connected components do the work; only the share rule is ours.
"""
from __future__ import annotations

import numpy as np
from scipy.sparse.csgraph import connected_components
from scipy.spatial import cKDTree


def second_piece_share(points: np.ndarray, gap: float) -> float:
    """points (M, 3) -> the share of them in the second-largest piece, pieces being linked by
    neighbours closer than `gap` x the median nearest-neighbour spacing (0 for one piece)."""
    if len(points) < 3:
        return 0.0
    tree = cKDTree(points)
    spacing = float(np.median(tree.query(points, 2)[0][:, 1]))
    if spacing <= 0:                                        # duplicated points: one location, one piece
        return 0.0
    links = tree.sparse_distance_matrix(tree, gap * spacing, output_type="coo_matrix")
    _, label = connected_components(links, directed=False)
    sizes = np.sort(np.bincount(label))[::-1]
    return float(sizes[1]) / len(points) if len(sizes) > 1 else 0.0
