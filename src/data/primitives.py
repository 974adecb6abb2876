"""Solid primitives with exact signed distances and area-uniform surface samples.

Each primitive lives in its own local frame (`rotation` columns are its axes in the parent
frame, `origin` its centre): parent = rotation @ local + origin. Distances are exact; a union of
primitives takes the minimum (exact outside the union, a bound inside), see `part_shape.py`.
These few closed-form SDFs are written by hand: no installed library offers analytic SDFs with
matching surface samplers.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np


def rotation_zyx(yaw: float = 0.0, pitch: float = 0.0, roll: float = 0.0) -> np.ndarray:
    """R = Rz(yaw) @ Ry(pitch) @ Rx(roll), angles in radians. Shape (3, 3)."""
    cy, sy, cp, sp, cr, sr = math.cos(yaw), math.sin(yaw), math.cos(pitch), math.sin(pitch), math.cos(roll), math.sin(roll)
    rz = np.array([[cy, -sy, 0.0], [sy, cy, 0.0], [0.0, 0.0, 1.0]])
    ry = np.array([[cp, 0.0, sp], [0.0, 1.0, 0.0], [-sp, 0.0, cp]])
    rx = np.array([[1.0, 0.0, 0.0], [0.0, cr, -sr], [0.0, sr, cr]])
    return rz @ ry @ rx


def rotation_from_z(direction: np.ndarray) -> np.ndarray:
    """A rotation whose third column is the unit vector along `direction` (3,)."""
    z = np.asarray(direction, dtype=float)
    z = z / np.linalg.norm(z)
    helper = np.array([1.0, 0.0, 0.0]) if abs(z[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    x = np.cross(helper, z)
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    return np.stack([x, y, z], axis=1)


@dataclass
class Primitive:
    """Base class: subclasses give `_local_sdf`, `_local_sample`, `area`, `_half_span`, `transformed`."""

    origin: np.ndarray = field(default_factory=lambda: np.zeros(3))
    rotation: np.ndarray = field(default_factory=lambda: np.eye(3))

    def to_local(self, points: np.ndarray) -> np.ndarray:
        return (points - self.origin) @ self.rotation

    def sdf(self, points: np.ndarray) -> np.ndarray:
        """Signed distance at parent-frame points (M, 3) -> (M,); negative inside."""
        return self._local_sdf(self.to_local(points))

    def sample_surface(self, n: int, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
        """n area-uniform surface points and outward unit normals, both (n, 3), parent frame."""
        q, nrm = self._local_sample(n, rng)
        return q @ self.rotation.T + self.origin, nrm @ self.rotation.T

    def aabb(self, rotation: np.ndarray | None = None) -> np.ndarray:
        """Exact (2, 3) min/max corners of the primitive after rotating it by `rotation` about the
        parent origin (identity by default)."""
        rotation = np.eye(3) if rotation is None else rotation
        centre = rotation @ self.origin
        half = self._half_span(rotation @ self.rotation)
        return np.stack([centre - half, centre + half])

    def transformed(self, scale: float, offset: np.ndarray) -> "Primitive":
        """This primitive after p -> scale * p + offset (uniform scale keeps the SDF exact)."""
        raise NotImplementedError

    # subclass interface
    def _local_sdf(self, q: np.ndarray) -> np.ndarray:
        raise NotImplementedError

    def _local_sample(self, n: int, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
        raise NotImplementedError

    @property
    def area(self) -> float:
        raise NotImplementedError

    def _half_span(self, axes: np.ndarray) -> np.ndarray:
        """Half extent along each parent axis when the local axes are the columns of `axes`."""
        raise NotImplementedError


@dataclass
class Box(Primitive):
    """Axis-aligned box in its frame with half sizes `half` (3,)."""

    half: np.ndarray = field(default_factory=lambda: np.full(3, 0.5))

    def _local_sdf(self, q: np.ndarray) -> np.ndarray:
        d = np.abs(q) - self.half
        outside = np.linalg.norm(np.maximum(d, 0.0), axis=1)
        return outside + np.minimum(d.max(axis=1), 0.0)

    @property
    def area(self) -> float:
        hx, hy, hz = self.half
        return 8.0 * (hx * hy + hy * hz + hx * hz)

    def _half_span(self, axes):
        return np.abs(axes) @ np.asarray(self.half, dtype=float)

    def _local_sample(self, n, rng):
        h = np.asarray(self.half, dtype=float)
        face_axis = np.array([0, 0, 1, 1, 2, 2])
        face_sign = np.array([1.0, -1.0, 1.0, -1.0, 1.0, -1.0])
        other = [(1, 2), (1, 2), (0, 2), (0, 2), (0, 1), (0, 1)]
        face_area = np.array([h[a] * h[b] for a, b in other])
        face = rng.choice(6, size=n, p=face_area / face_area.sum())
        q = rng.uniform(-1.0, 1.0, size=(n, 3)) * h
        axis = face_axis[face]
        q[np.arange(n), axis] = face_sign[face] * h[axis]
        nrm = np.zeros((n, 3))
        nrm[np.arange(n), axis] = face_sign[face]
        return q, nrm

    def transformed(self, scale, offset):
        return Box(origin=scale * self.origin + offset, rotation=self.rotation, half=scale * np.asarray(self.half, float))


@dataclass
class Cylinder(Primitive):
    """Capped cylinder along the local z axis: radius, half height."""

    radius: float = 0.5
    half_height: float = 0.5

    def _local_sdf(self, q):
        d = np.stack([np.linalg.norm(q[:, :2], axis=1) - self.radius, np.abs(q[:, 2]) - self.half_height], axis=1)
        return np.minimum(d.max(axis=1), 0.0) + np.linalg.norm(np.maximum(d, 0.0), axis=1)

    @property
    def area(self) -> float:
        return 2 * math.pi * self.radius * (2 * self.half_height) + 2 * math.pi * self.radius**2

    def _half_span(self, axes):
        along = np.abs(axes[:, 2])
        return self.radius * np.sqrt(np.clip(1.0 - along**2, 0.0, 1.0)) + self.half_height * along

    def _local_sample(self, n, rng):
        side = 2 * math.pi * self.radius * 2 * self.half_height
        cap = math.pi * self.radius**2
        part = rng.choice(3, size=n, p=np.array([side, cap, cap]) / (side + 2 * cap))
        theta = rng.uniform(0, 2 * math.pi, n)
        r = np.where(part == 0, self.radius, self.radius * np.sqrt(rng.uniform(0, 1, n)))
        z = np.where(part == 0, rng.uniform(-self.half_height, self.half_height, n),
                     np.where(part == 1, self.half_height, -self.half_height))
        q = np.stack([r * np.cos(theta), r * np.sin(theta), z], axis=1)
        nrm = np.zeros((n, 3))
        nrm[part == 0, 0] = np.cos(theta[part == 0])
        nrm[part == 0, 1] = np.sin(theta[part == 0])
        nrm[part == 1, 2] = 1.0
        nrm[part == 2, 2] = -1.0
        return q, nrm

    def transformed(self, scale, offset):
        return Cylinder(origin=scale * self.origin + offset, rotation=self.rotation,
                        radius=scale * self.radius, half_height=scale * self.half_height)


@dataclass
class Capsule(Primitive):
    """Points within `radius` of the local z segment [-half_length, half_length] (a sphere at 0)."""

    radius: float = 0.1
    half_length: float = 0.5

    def _local_sdf(self, q):
        axis_point = np.clip(q[:, 2], -self.half_length, self.half_length)
        d = q.copy()
        d[:, 2] -= axis_point
        return np.linalg.norm(d, axis=1) - self.radius

    @property
    def area(self) -> float:
        return 2 * math.pi * self.radius * 2 * self.half_length + 4 * math.pi * self.radius**2

    def _half_span(self, axes):
        return self.half_length * np.abs(axes[:, 2]) + self.radius

    def _local_sample(self, n, rng):
        side = 2 * math.pi * self.radius * 2 * self.half_length
        ball = 4 * math.pi * self.radius**2
        on_side = rng.uniform(0, side + ball, n) < side
        direction = rng.normal(size=(n, 3))
        direction /= np.linalg.norm(direction, axis=1, keepdims=True)
        theta = rng.uniform(0, 2 * math.pi, n)
        side_dir = np.stack([np.cos(theta), np.sin(theta), np.zeros(n)], axis=1)
        nrm = np.where(on_side[:, None], side_dir, direction)
        centre_z = np.where(on_side, rng.uniform(-self.half_length, self.half_length, n),
                            np.sign(direction[:, 2]) * self.half_length)
        q = self.radius * nrm
        q[:, 2] += centre_z
        return q, nrm

    def transformed(self, scale, offset):
        return Capsule(origin=scale * self.origin + offset, rotation=self.rotation,
                       radius=scale * self.radius, half_length=scale * self.half_length)


def box(center, size, yaw: float = 0.0, pitch: float = 0.0, roll: float = 0.0) -> Box:
    """A box of full `size` (3,) centred at `center`, rotated by yaw/pitch/roll (radians)."""
    return Box(origin=np.asarray(center, float), rotation=rotation_zyx(yaw, pitch, roll), half=np.asarray(size, float) / 2)


def cylinder_between(a, b, radius: float) -> Cylinder:
    """A capped cylinder whose axis runs from point a to point b."""
    a, b = np.asarray(a, float), np.asarray(b, float)
    return Cylinder(origin=(a + b) / 2, rotation=rotation_from_z(b - a), radius=radius, half_height=np.linalg.norm(b - a) / 2)


def capsule_between(a, b, radius: float) -> Capsule:
    """A capsule around the segment from a to b."""
    a, b = np.asarray(a, float), np.asarray(b, float)
    length = np.linalg.norm(b - a)
    rotation = rotation_from_z(b - a) if length > 0 else np.eye(3)
    return Capsule(origin=(a + b) / 2, rotation=rotation, radius=radius, half_length=length / 2)
