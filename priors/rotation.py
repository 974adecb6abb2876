"""Rotation conventions of the object-centric network.

angles = (yaw, pitch, roll); R = Rz(yaw) @ Ry(pitch) @ Rx(roll) (as `src.data.primitives.rotation_zyx`).
An observed object is `rotate(canonical, R)`; f_R predicts the angles and `canonicalise`
undoes them: canonicalise(rotate(x, a), a) == x.
"""
from __future__ import annotations

import math

import torch


def euler_to_matrix(angles: torch.Tensor) -> torch.Tensor:
    """angles (..., 3) radians -> rotation matrices (..., 3, 3)."""
    yaw, pitch, roll = angles.unbind(-1)
    cy, sy, cp, sp, cr, sr = yaw.cos(), yaw.sin(), pitch.cos(), pitch.sin(), roll.cos(), roll.sin()
    one, zero = torch.ones_like(yaw), torch.zeros_like(yaw)
    rz = torch.stack([cy, -sy, zero, sy, cy, zero, zero, zero, one], -1).reshape(*yaw.shape, 3, 3)
    ry = torch.stack([cp, zero, sp, zero, one, zero, -sp, zero, cp], -1).reshape(*yaw.shape, 3, 3)
    rx = torch.stack([one, zero, zero, zero, cr, -sr, zero, sr, cr], -1).reshape(*yaw.shape, 3, 3)
    return rz @ ry @ rx


def matrix_to_euler(m: torch.Tensor) -> torch.Tensor:
    """rotation matrices (..., 3, 3) -> angles (..., 3) with euler_to_matrix(angles) == m (pitch in
    [-90°, 90°])."""
    yaw = torch.atan2(m[..., 1, 0], m[..., 0, 0])
    pitch = torch.asin((-m[..., 2, 0]).clamp(-1.0, 1.0))
    roll = torch.atan2(m[..., 2, 1], m[..., 2, 2])
    return torch.stack([yaw, pitch, roll], -1)


def rotate(points: torch.Tensor, angles: torch.Tensor) -> torch.Tensor:
    """points (B, N, 3) rotated by angles (B, 3): x -> R x."""
    return points @ euler_to_matrix(angles).transpose(-1, -2)


def canonicalise(points: torch.Tensor, angles: torch.Tensor) -> torch.Tensor:
    """Undo `rotate`: x -> R^T x, for points (B, N, 3) and angles (B, 3)."""
    return points @ euler_to_matrix(angles)


def wrap_angle(a: torch.Tensor) -> torch.Tensor:
    """Wrap to [-pi, pi)."""
    return torch.remainder(a + math.pi, 2 * math.pi) - math.pi


def random_angles(b: int, generator: torch.Generator, max_tilt_deg: float) -> torch.Tensor:
    """(b, 3): yaw U(-180°, 180°), pitch and roll U(-max_tilt, max_tilt)."""
    u = torch.rand(b, 3, generator=generator) * 2 - 1
    return u * torch.tensor([math.pi, math.radians(max_tilt_deg), math.radians(max_tilt_deg)])
