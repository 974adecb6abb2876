"""Colours for synthetic rooms (`data.rooms.colours`, our option), drawn when a room is loaded.

Generated rooms hold geometry only. For a segmentation network that reads colours
(`seg.backbone.colour`) each room is painted as real rooms tend to look: every object class one colour
per room (a room's chairs match, so colour alone never separates two chairs), each object's brightness
a little off its class's, the floor and the walls their own muted colours, and per-point noise as a
scan's. The draw is a pure function of the room's id, so the cached room files are unchanged.
"""
from __future__ import annotations

import colorsys

import numpy as np

from src.core.errors import GrabsError
from src.core.seeding import make_rng
from src.data.scene import Scene

COLOUR_MODES = ("per_class",)
FLOOR_BAND = 0.02        # points this close above the lowest point, outside every object, are the floor
POINT_NOISE = 0.03       # per-point RGB noise (std)


def _hsv(rng: np.random.Generator, saturation: tuple[float, float], value: tuple[float, float]) -> np.ndarray:
    return np.array(colorsys.hsv_to_rgb(rng.uniform(0, 1), rng.uniform(*saturation), rng.uniform(*value)))


def room_colours(scene: Scene, mode: str) -> np.ndarray:
    """(N, 3) float32 RGB in [0, 1] for a synthetic room with instance and semantic labels."""
    if mode not in COLOUR_MODES:
        raise GrabsError(f"data.rooms.colours must be null or one of {', '.join(COLOUR_MODES)}, got {mode!r}")
    rng = make_rng(0, "room-colours", scene.scene_id)
    colours = np.empty((scene.num_points, 3))
    background = scene.instance == 0
    floor = background & (scene.points[:, 2] - scene.points[:, 2].min() < FLOOR_BAND)
    colours[floor] = _hsv(rng, (0.05, 0.4), (0.3, 0.7))
    colours[background & ~floor] = _hsv(rng, (0.0, 0.2), (0.6, 0.95))
    class_colour = {int(c): _hsv(rng, (0.05, 0.6), (0.25, 0.9)) for c in np.unique(scene.semantic[~background])}
    for inst in np.unique(scene.instance[~background]):
        members = scene.instance == inst
        semantic = int(np.bincount(scene.semantic[members]).argmax())
        colours[members] = class_colour[semantic] * rng.uniform(0.85, 1.15)
    colours += rng.normal(0.0, POINT_NOISE, colours.shape)
    return np.clip(colours, 0.0, 1.0).astype(np.float32)
