"""The written-out instance palette is matplotlib's tab10 then Dark2."""
import numpy as np

from src.data.palette import BACKGROUND_RGB, PALETTE, instance_colors


def test_palette_is_matplotlibs_tab10_then_dark2():
    import matplotlib

    tables = matplotlib.colormaps["tab10"](np.arange(10)), matplotlib.colormaps["Dark2"](np.arange(8))
    np.testing.assert_allclose(PALETTE, np.concatenate(tables)[:, :3], atol=1e-12)
    colors = instance_colors(np.array([0, 1, 18, 19, -1]))
    np.testing.assert_allclose(colors, [BACKGROUND_RGB, PALETTE[0], PALETTE[17], PALETTE[0], BACKGROUND_RGB])
