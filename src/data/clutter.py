"""EFEM-style clutter for the prior's input: fragments of other objects, a floor or wall plane,
ball-shaped holes and Gaussian noise (docs/design.md §1). Works on canonical-frame clouds."""
from __future__ import annotations

import numpy as np


def _ball_crop(points: np.ndarray, rng: np.random.Generator, n: int) -> np.ndarray:
    """The n points of `points` nearest to a random one of them: a compact fragment."""
    centre = points[rng.integers(len(points))]
    order = np.argsort(np.linalg.norm(points - centre, axis=1))
    return points[order[: min(n, len(points))]]


def vertical_cut(points: np.ndarray, rng: np.random.Generator, keep: tuple[float, float]) -> np.ndarray:
    """The side of a random vertical plane holding a fraction U(keep) of the points (N, 3),
    resampled with replacement to N points."""
    angle = rng.uniform(0.0, 2.0 * np.pi)
    proj = points[:, :2] @ np.array([np.cos(angle), np.sin(angle)])
    kept = points[proj <= np.quantile(proj, rng.uniform(*keep))]
    return kept[rng.choice(len(kept), size=len(points), replace=True)]


def add_clutter(points: np.ndarray, rng: np.random.Generator, others: list[np.ndarray], cfg) -> tuple[np.ndarray, np.ndarray]:
    """Clutter an object cloud (N, 3) while keeping N points.

    `others` are surface clouds of other objects (canonical frame); `cfg` is `data.objects.clutter`.
    Returns the cluttered cloud (N, 3) and `is_object` (N,) bool, False where a point was added.
    """
    n = len(points)
    pts = points.copy()
    p_cut = float(cfg.get("p_cut", 0.0))
    if p_cut > 0 and rng.random() < p_cut:  # no draw when off: the paper's random stream is unchanged
        # our option (p_cut 0 = the paper): only the side of a random vertical plane is observed,
        # a fraction U(cut_keep) of the points, while the SDF target stays the whole object, so the
        # prior learns to complete; a half object is then reconstructed whole and fails the Chamfer test
        pts = vertical_cut(pts, rng, tuple(cfg.cut_keep))
    if rng.random() < cfg.p_holes:
        for _ in range(int(rng.integers(1, cfg.max_holes + 1))):
            centre = pts[rng.integers(len(pts))]
            keep = np.linalg.norm(pts - centre, axis=1) > rng.uniform(*cfg.hole_radius)
            if keep.sum() >= n // 4:  # never carve the object away
                pts = pts[keep]
        pts = pts[rng.choice(len(pts), size=n, replace=len(pts) < n)]
    lo, hi = pts.min(axis=0), pts.max(axis=0)
    extra: list[np.ndarray] = []
    budget = int(n * rng.uniform(0.0, cfg.max_fragment_ratio))
    if others and rng.random() < cfg.p_fragments and budget > 0:
        n_frag = int(rng.integers(1, 4))
        for k in range(n_frag):
            other = others[int(rng.integers(len(others)))]
            other = other[rng.choice(len(other), size=min(len(other), n), replace=False)]  # match density
            frag = _ball_crop(other, rng, max(1, budget // n_frag))
            frag = frag - frag.mean(axis=0)
            direction = rng.normal(size=2)
            direction /= np.linalg.norm(direction)
            reach = (hi[:2] - lo[:2]).max() / 2 + rng.uniform(0.0, 0.25)  # touching or near the object
            frag = frag + np.array([*(direction * reach), rng.uniform(lo[2], hi[2])])
            extra.append(frag)
    if rng.random() < cfg.p_plane:
        m = max(1, int(n * rng.uniform(0.05, 0.25)))
        u, v = rng.uniform(-0.75, 0.75, m), rng.uniform(-0.75, 0.75, m)
        if rng.random() < 0.5:  # floor under the object
            plane = np.stack([u, v, np.full(m, lo[2])], axis=1)
        else:  # a wall behind or beside it
            axis = int(rng.integers(2))
            side = hi[axis] if rng.random() < 0.5 else lo[axis]
            plane = np.zeros((m, 3))
            plane[:, axis] = side
            plane[:, 1 - axis] = u
            plane[:, 2] = lo[2] + (v + 0.75) / 1.5 * (hi[2] - lo[2] + 0.3)
        extra.append(plane)
    is_object = np.ones(n, dtype=bool)
    if extra:
        added = np.concatenate(extra)[: int(n * cfg.max_fragment_ratio) + n // 4]
        slots = rng.choice(n, size=len(added), replace=False)
        pts[slots] = added
        is_object[slots] = False
    pts = pts + rng.normal(scale=cfg.noise_std, size=pts.shape)
    return pts.astype(np.float32), is_object


def structure_cloud(rng: np.random.Generator, n: int, size: tuple[float, float], wall_height: float,
                    noise_std: float) -> np.ndarray:
    """A cloud (n, 3) of room structure only, no object: a floor patch of side U(size), with no,
    one or two walls standing on its edges (a corner), up to `wall_height`. For the prior's
    negatives (`prior.negatives`): inputs that hold no object at all."""
    side = rng.uniform(*size, size=2)
    walls = int(rng.integers(3))
    height = rng.uniform(0.3, 1.0) * wall_height
    areas = np.array([side[0] * side[1], side[0] * height, side[1] * height])[: 1 + walls]
    counts = rng.multinomial(n, areas / areas.sum())
    parts = [np.stack([rng.uniform(0, side[0], counts[0]), rng.uniform(0, side[1], counts[0]), np.zeros(counts[0])], 1)]
    if walls >= 1:  # along the x edge
        parts.append(np.stack([rng.uniform(0, side[0], counts[1]), np.zeros(counts[1]), rng.uniform(0, height, counts[1])], 1))
    if walls == 2:  # along the y edge: a corner
        parts.append(np.stack([np.zeros(counts[2]), rng.uniform(0, side[1], counts[2]), rng.uniform(0, height, counts[2])], 1))
    pts = np.concatenate(parts)
    pts = pts + rng.normal(scale=noise_std, size=pts.shape)
    return pts[rng.permutation(n)].astype(np.float32)


def mixture_cloud(surfaces: list[np.ndarray], rng: np.random.Generator, n: int, max_share: float,
                  scale: tuple[float, float], noise_std: float) -> tuple[np.ndarray, np.ndarray]:
    """A cloud (n, 3) of pieces of several objects standing side by side on one floor, none holding
    more than `max_share` of the points. Each of `surfaces` (canonical (M, 3) clouds, two or more)
    gives one piece: the part nearest a random point of it, holding U(0.3, 1) of the object (the
    whole object at 1), scaled by U(scale); each piece touches or nearly touches the one before.
    Returns the cloud and each point's piece (n,) int. For the prior's negatives
    (`prior.negatives.mixture`): inputs that hold no single object."""
    k = len(surfaces)
    shares = rng.dirichlet(np.full(k, 2.0))
    while shares.max() > max_share:
        shares = rng.dirichlet(np.full(k, 2.0))
    counts = rng.multinomial(n, shares)
    pieces, previous = [], None
    for surface, count in zip(surfaces, counts):
        piece = _ball_crop(surface, rng, max(1, int(len(surface) * rng.uniform(0.3, 1.0))))
        piece = (piece - piece.mean(axis=0)) * rng.uniform(*scale)
        piece[:, 2] -= piece[:, 2].min()
        radius = np.abs(piece[:, :2]).max()
        if previous is not None:
            centre, reach = previous
            direction = rng.normal(size=2)
            direction /= np.linalg.norm(direction)
            piece[:, :2] += centre + direction * (reach + radius) * rng.uniform(0.7, 1.0)
        previous = (piece[:, :2].mean(axis=0), radius)
        pieces.append(piece[rng.choice(len(piece), size=count, replace=len(piece) < count)])
    pts, piece = np.concatenate(pieces), np.repeat(np.arange(k), counts)
    pts = pts + rng.normal(scale=noise_std, size=pts.shape)
    order = rng.permutation(n)
    return pts[order].astype(np.float32), piece[order]


def cylinder_crop_on_floor(surface: np.ndarray, rng: np.random.Generator, n: int, keep: tuple[float, float],
                           radius: tuple[float, float], floor_share: tuple[float, float],
                           noise_std: float, p_wall: float = 0.0, wall_height: float = 1.2) -> np.ndarray:
    """A cloud (n, 3) like a container placed off-centre over an object standing on the floor: the
    part of `surface` (a canonical (M, 3) cloud) inside a vertical cylinder of radius U(radius)
    holding U(keep) of the object, and a U(floor_share) fraction of structure points inside the
    cylinder: the floor over its disc at the object's base and, with probability `p_wall`, a wall
    of `wall_height` just behind the object where that wall crosses the disc (the structure points
    split between wall and floor by the wall's area against the whole disc's; floor beyond the wall
    is dropped). For the prior's negatives
    (`prior.negatives.on_floor`): part of an object, or an object beside much room structure.
    Draws centres until the kept share falls inside `keep` (at most 50 tries, then the closest)."""
    mean_xy = surface[:, :2].mean(axis=0)
    xy = surface[:, :2] - mean_xy
    extent = float(np.abs(xy).max())
    target = rng.uniform(*keep)
    best = None
    for _ in range(50):
        r = rng.uniform(*radius)
        direction = rng.normal(size=2)
        centre = direction / np.linalg.norm(direction) * rng.uniform(0.0, extent + r)
        inside = np.linalg.norm(xy - centre, axis=1) < r
        gap = abs(inside.mean() - target)
        if inside.any() and (best is None or gap < best[0]):
            best = (gap, inside, centre, r)
        if keep[0] <= inside.mean() <= keep[1]:
            break
    _, inside, centre, r = best
    n_structure = int(round(n * rng.uniform(*floor_share)))
    piece = surface[inside]
    piece = piece[rng.choice(len(piece), size=n - n_structure, replace=len(piece) < n - n_structure)]
    # optional wall: a vertical plane with normal `normal`, just beyond the object's far side
    wall = None
    if p_wall > 0 and rng.random() < p_wall:
        angle = rng.uniform(0.0, 2.0 * np.pi)
        normal = np.array([np.cos(angle), np.sin(angle)])
        offset = float((xy @ normal).max()) + rng.uniform(0.0, 0.1)
        depth = offset - float(centre @ normal)          # signed distance of the wall from the disc's centre
        if abs(depth) < r:
            wall = (normal, offset, 2.0 * np.sqrt(r**2 - depth**2))
    floor_area = np.pi * r**2
    n_wall = 0
    if wall is not None:
        wall_area = wall[2] * wall_height
        n_wall = int(round(n_structure * wall_area / (wall_area + floor_area)))
    floor = np.empty((0, 2))
    while len(floor) < n_structure - n_wall:   # uniform on the disc, on the object's side of the wall
        a, d = rng.uniform(0.0, 2.0 * np.pi, n), r * np.sqrt(rng.uniform(0.0, 1.0, n))
        cand = centre + np.stack([d * np.cos(a), d * np.sin(a)], axis=1)
        if wall is not None:
            cand = cand[cand @ wall[0] <= wall[1]]
        floor = np.concatenate([floor, cand])
    floor = floor[: n_structure - n_wall]
    parts = [piece, np.column_stack([floor + mean_xy, np.full(len(floor), surface[:, 2].min())])]
    if wall is not None:
        normal, offset, chord = wall
        along = np.array([-normal[1], normal[0]])
        foot = normal * offset + along * (float(centre @ along) + rng.uniform(-0.5, 0.5, n_wall)[:, None] * chord)
        height = surface[:, 2].min() + rng.uniform(0.0, wall_height, n_wall)
        parts.append(np.column_stack([foot + mean_xy, height]))
    pts = np.concatenate(parts)
    pts = pts + rng.normal(scale=noise_std, size=pts.shape)
    return pts[rng.permutation(n)].astype(np.float32)
