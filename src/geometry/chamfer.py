"""The two-sided Chamfer distance between point sets (the prior's verdict measure)."""
from __future__ import annotations

import numpy as np
from scipy.spatial import cKDTree


def chamfer_distance(a: np.ndarray, b: np.ndarray) -> float:
    """Two-sided Chamfer distance: the mean of the two mean nearest-neighbour distances (unsquared)."""
    da, _ = cKDTree(b).query(a)
    db, _ = cKDTree(a).query(b)
    return float(0.5 * (da.mean() + db.mean()))
