"""Yaw symmetries of objects: the turns about the vertical axis that map an object onto itself.

A box-like cabinet or a flat phone has a 180° twin, so no f_R can tell those turns apart. The
evaluation measures yaw errors up to these turns, and the option `prior.orientation.symmetric_loss`
trains f_R against the nearest of them (`symmetric_targets`).
"""
from __future__ import annotations

import math

import numpy as np
import torch

from src.geometry.chamfer import chamfer_distance
from priors.rotation import euler_to_matrix, matrix_to_euler

QUARTER_TURNS = (0.0, math.pi / 2, math.pi, 3 * math.pi / 2)


def yaw_matrix(angle: float) -> np.ndarray:
    """(3, 3) rotation by `angle` (radians) about the vertical axis."""
    c, s = math.cos(angle), math.sin(angle)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def yaw_symmetries(surface: np.ndarray, tolerance: float = 0.01) -> list[float]:
    """Turns about the vertical axis (multiples of 90°, in radians, 0 included) that map an object's
    surface samples (M, 3) onto themselves. The samples are split in two halves A, B; a turn counts
    when Chamfer(A, turned B) (about the xy centroid) exceeds the sampling noise Chamfer(A, B) by
    less than `tolerance` (object units). A box-like cabinet or a flat phone has a 180° twin, so
    f_R cannot tell those turns apart."""
    centred = surface - np.array([*surface[:, :2].mean(0), 0.0])
    a_half, b_half = centred[0::2], centred[1::2]
    noise = chamfer_distance(a_half, b_half)
    turns = [0.0]
    for k in (1, 2, 3):
        a = k * math.pi / 2
        if chamfer_distance(a_half, b_half @ yaw_matrix(a).T) < noise + tolerance:
            turns.append(a)
    return turns


def symmetric_yaw_error(error: float, turns: list[float]) -> float:
    """|yaw error| (radians) up to the object's own symmetric turns."""
    return min(abs(math.remainder(error - t, 2 * math.pi)) for t in turns)


def turn_flags(turns: list[float]) -> np.ndarray:
    """`yaw_symmetries`' turns -> (4,) bool over QUARTER_TURNS."""
    return np.array([any(abs(math.remainder(q - t, 2 * math.pi)) < 1e-6 for t in turns) for q in QUARTER_TURNS])


def symmetric_targets(angles: torch.Tensor) -> torch.Tensor:
    """angles (B, 3) of observed = R(angles) canonical -> (B, 4, 3): the angles of R(angles) Rz(q) for
    each quarter turn q, i.e. the same observation when the object is symmetric under q."""
    q = torch.tensor(QUARTER_TURNS, dtype=angles.dtype, device=angles.device)
    turn = torch.zeros(len(QUARTER_TURNS), 3, dtype=angles.dtype, device=angles.device)
    turn[:, 0] = q
    m = euler_to_matrix(angles)[:, None] @ euler_to_matrix(turn)[None]    # (B, 4, 3, 3)
    return matrix_to_euler(m)
