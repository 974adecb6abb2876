"""Connected pieces of a point set, in units of its own point spacing. Two of our options use them
(both off in the paper): the reward's split check `rl.reward.split` (a candidate whose second piece
is large is several objects) and the segmentation post-processing `seg.inference.piece_gap` (a
predicted mask splits into its pieces).

A single object's surface, sampled as a scan samples it, is one connected piece at a few point
spacings; the points of two objects standing apart fall into two. The gap is measured in units of
the set's own median nearest-neighbour spacing, so it needs no scale of the scene and holds for
the env's subsampled container slots as for full-resolution masks. Objects that touch stay one
piece. scipy's k-d tree and connected components do the work; only the rules on top are ours.
"""
from __future__ import annotations

import numpy as np


def piece_labels(points: np.ndarray, gap: float) -> np.ndarray:
    """points (M, 3), M >= 3 -> piece label (M,) int, pieces being linked by neighbours closer than
    `gap` x the median nearest-neighbour spacing (all 0 when the points share one location)."""
    from scipy.sparse import coo_matrix           # here: scipy's import is most of a segment run's start-up
    from scipy.sparse.csgraph import connected_components
    from scipy.spatial import cKDTree

    tree = cKDTree(points)
    spacing = float(np.median(tree.query(points, 2)[0][:, 1]))
    if spacing <= 0:                                        # duplicated points: one location, one piece
        return np.zeros(len(points), dtype=np.int64)
    pairs = tree.query_pairs(gap * spacing, output_type="ndarray")            # (E, 2), i < j
    m = len(points)
    links = coo_matrix((np.ones(len(pairs), dtype=np.int8), (pairs[:, 0], pairs[:, 1])), shape=(m, m))
    return connected_components(links, directed=False)[1]


def second_piece_share(points: np.ndarray, gap: float) -> float:
    """points (M, 3) -> the share of them in the second-largest piece (0 for one piece)."""
    if len(points) < 3:
        return 0.0
    sizes = np.sort(np.bincount(piece_labels(points, gap)))[::-1]
    return float(sizes[1]) / len(points) if len(sizes) > 1 else 0.0


def mask_pieces(points: np.ndarray, mask: np.ndarray, gap: float, min_points: int = 1,
                min_share: float = 0.0) -> np.ndarray:
    """points (N, 3), mask (N,) bool -> its pieces (P, N) bool, largest first, each holding at least
    `min_points` points and `min_share` of the mask's (a mask of fewer than 3 points is one piece)."""
    idx = np.flatnonzero(mask)
    labels = piece_labels(points[idx], gap) if len(idx) >= 3 else np.zeros(len(idx), dtype=np.int64)
    sizes = np.bincount(labels, minlength=1)
    floor = max(int(min_points), 1, min_share * len(idx))
    order = [p for p in np.argsort(-sizes, kind="stable") if sizes[p] >= floor]
    out = np.zeros((len(order), len(mask)), dtype=bool)
    for row, p in enumerate(order):
        out[row, idx[labels == p]] = True
    return out
