"""Instance colours shared by the pictures, the 3D pages and the PLY files: matplotlib's tab10 then
Dark2 colours, written out here so that segmenting a scan needs no plotting library
(tests/data/test_palette.py checks them against matplotlib's tables)."""
from __future__ import annotations

import numpy as np

BACKGROUND_RGB = (0.78, 0.78, 0.78)
PALETTE_HEX = ("#1f77b4", "#ff7f0e", "#2ca02c", "#d62728", "#9467bd", "#8c564b", "#e377c2", "#7f7f7f", "#bcbd22",
               "#17becf",                                                        # tab10
               "#1b9e77", "#d95f02", "#7570b3", "#e7298a", "#66a61e", "#e6ab02", "#a6761d", "#666666")   # Dark2
PALETTE = np.array([[int(h[i:i + 2], 16) / 255.0 for i in (1, 3, 5)] for h in PALETTE_HEX])


def instance_colors(instance: np.ndarray) -> np.ndarray:
    """(N,) instance ids -> (N, 3) RGB; id 0 (background) is light grey, others a fixed palette."""
    colors = PALETTE[(np.asarray(instance) - 1) % len(PALETTE)]
    colors[np.asarray(instance) <= 0] = BACKGROUND_RGB
    return colors
