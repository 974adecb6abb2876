"""Coarse-to-fine SDF volumes: the dense marching-cubes grid, evaluated only near the level set.

The reward reconstructs every candidate by marching cubes on `grid_points(R, extent)`, and the
decoder evaluations dominate its cost. Marching cubes only reads a node's value on cubes whose
corners change sign; everywhere else it only needs the sign. So:

* Lattices. Level s (a power of two) uses the fine indices {0, s, 2s, ...} plus the last index
  R-1 on each axis, so every level is a subset of the exact fine grid for any R (R = 32 has
  R-1 = 31 prime: the last cell of a level is then shorter than s, never outside the grid).
  Level s/2 contains level s, and cell k of level s splits into cells 2k and 2k+1 of level s/2
  (the second one absent when the short last cell has length <= s/2).
* Refinement. A cell of level s is refined when its corner values (minus `level`) differ in sign
  or their smallest magnitude is <= margin_s = lipschitz * (sqrt(3)/2) * s * spacing. Every point
  of a cell lies within half a diagonal of some corner, so an SDF that is `lipschitz`-Lipschitz
  cannot vanish in an unrefined cell. Refined cells of level 1 are fine cubes: all their corners
  are evaluated.
* Fill. A fine node never evaluated lies in an unrefined ("leaf") cell; it gets that cell's sign
  times the cell's smallest corner magnitude (> margin_s >= 0, never 0), so marching cubes sees
  the true sign and no crossing there.

Exactness: evaluated nodes use the same float32 coordinates as the dense grid, so their values
are the dense values as long as `sdf_fn` is row-independent to the last bit (tested). When the
SDF respects the Lipschitz bound every sign-changing fine cube lies in refined cells, so its 8
corners are exact, and every other node has its true sign: marching cubes returns the same mesh.
A learned decoder is not exactly 1-Lipschitz: `lipschitz` is a config knob (larger = safer and
slower; inf = dense).
"""
from __future__ import annotations

import math
from typing import Callable

import numpy as np
import torch

from src.core.device import to_numpy
from src.geometry.mesh_extraction import grid_points

# decoder rows per network call. Measured on the quick decoder (3 x 128), 2 threads: 1.15 us per
# query for calls of 2048-16384 rows, 1.6 at 32768, 2.0 at 65536, 2.5 at 131072 (activations
# spill the caches). A fixed size, not one per shape: a batch of 25 shapes at 4096 rows each
# ran at 2.5 us per query
ROWS_PER_CALL = 8192

SDFFn = Callable[[torch.Tensor | None, torch.Tensor], torch.Tensor]  # (z (B, L) | None, q (B, Q, 3)) -> (B, Q)


def _lattice(resolution: int, step: int) -> np.ndarray:
    """Fine indices of the level-`step` lattice on one axis: 0, s, 2s, ... and always R-1."""
    idx = np.arange(0, resolution, step)
    return idx if idx[-1] == resolution - 1 else np.append(idx, resolution - 1)


def _auto_step(resolution: int, coarse_resolution: int) -> int:
    """Largest power of two s whose lattice has at least `coarse_resolution` nodes per axis."""
    s = 1
    while -(-(resolution - 1) // (2 * s)) >= coarse_resolution - 1:  # ceil: the short last cell counts
        s *= 2
    return s


def _corners(a: np.ndarray) -> list[np.ndarray]:
    """The 8 corner views of a node array (B, n+1, n+1, n+1) -> each (B, n, n, n), one per cell."""
    return [a[:, i:a.shape[1] - 1 + i, j:a.shape[2] - 1 + j, k:a.shape[3] - 1 + k]
            for i in (0, 1) for j in (0, 1) for k in (0, 1)]


def _cells_to_nodes(cells: np.ndarray) -> np.ndarray:
    """Cell mask (B, n, n, n) -> node mask (B, n+1, n+1, n+1): the corners of any marked cell."""
    b, n = cells.shape[0], cells.shape[1]
    nodes = np.zeros((b, n + 1, n + 1, n + 1), dtype=bool)
    for view in _corners(nodes):
        view |= cells
    return nodes


def _upsample(cells: np.ndarray, n_child: int) -> np.ndarray:
    """Parent cell mask (B, n, n, n) -> child mask (B, m, m, m): child c has parent c // 2."""
    parent = np.arange(n_child) // 2
    return cells[:, parent][:, :, parent][:, :, :, parent]


def _to_numpy(values) -> np.ndarray:
    values = to_numpy(values) if torch.is_tensor(values) else np.asarray(values)
    return values.astype(np.float32, copy=False)


@torch.no_grad()
def _evaluate(sdf_fn: SDFFn, z: torch.Tensor | None, points: torch.Tensor, flat: list[np.ndarray],
              chunk: int, packing: str) -> tuple[list[np.ndarray], int, int]:
    """Values at per-shape flat fine indices, all shapes in shared calls.

    points (R^3, 3) float32 grid; flat: B index arrays of different lengths.
    packing "pad": calls of (B, <= chunk, 3); shorter lists are padded with their first index (or
    node 0) and the padded results dropped. "ragged": all shapes' queries in one row each,
    sdf_fn(z[shape of each query] (N, L), queries (N, 1, 3)) with N <= chunk, so no work is
    wasted on padding when shapes need very different counts (the same contract: N "shapes" of
    one query). Returns (B value arrays float32, queries sent incl. padding, calls).
    """
    out = [np.empty(len(f), dtype=np.float32) for f in flat]
    sent = calls = 0
    if packing == "ragged" and z is not None:
        owner = np.concatenate([np.full(len(f), b, dtype=np.int64) for b, f in enumerate(flat)])
        idx = np.concatenate(flat).astype(np.int64)
        values = np.empty(len(idx), dtype=np.float32)
        # equal calls of at most `chunk` rows: no short last call (a matrix product on a handful of
        # rows takes another kernel, which rounds differently from the dense grid's)
        cuts = np.linspace(0, len(idx), -(-len(idx) // chunk) + 1).round().astype(int)
        for lo, hi in zip(cuts[:-1], cuts[1:]):
            sl = slice(lo, hi)
            v = sdf_fn(z[torch.from_numpy(owner[sl]).to(z.device)], points[torch.from_numpy(idx[sl]).to(points.device)][:, None, :])
            values[sl] = _to_numpy(v)[:, 0]
            sent, calls = sent + len(idx[sl]), calls + 1
        bounds = np.cumsum([0] + [len(f) for f in flat])
        return [values[bounds[b]:bounds[b + 1]] for b in range(len(flat))], sent, calls
    if packing not in ("pad", "ragged"):
        raise ValueError(f"packing must be pad or ragged, got {packing!r}")
    longest = max(len(f) for f in flat)
    for lo in range(0, longest, chunk):
        parts = [f[lo:lo + chunk] for f in flat]
        width = max(len(p) for p in parts)
        idx = np.zeros((len(flat), width), dtype=np.int64)
        for b, p in enumerate(parts):
            idx[b, :len(p)] = p
            idx[b, len(p):] = p[0] if len(p) else 0
        values = _to_numpy(sdf_fn(z, points[torch.from_numpy(idx).to(points.device)]))
        for b, p in enumerate(parts):
            out[b][lo:lo + len(p)] = values[b, :len(p)]
        sent, calls = sent + idx.size, calls + 1
    return out, sent, calls


def _batch_size(z: torch.Tensor | None) -> int:
    return 1 if z is None else int(z.shape[0])


@torch.no_grad()
def sdf_volume_dense(sdf_fn: SDFFn, z: torch.Tensor | None, resolution: int, extent: float,
                     chunk: int = 65536) -> np.ndarray:
    """Reference: `sdf_fn` on every node of `grid_points(R, extent)` -> (B, R, R, R) float32."""
    pts = torch.from_numpy(grid_points(resolution, extent)[0]).float()
    if z is not None:
        pts = pts.to(z.device)  # the grid goes where the latents are
    b = _batch_size(z)
    out = []
    for lo in range(0, len(pts), chunk):
        q = pts[lo:lo + chunk][None].expand(b, -1, -1)
        out.append(_to_numpy(sdf_fn(z, q)))
    return np.concatenate(out, axis=1).reshape(b, resolution, resolution, resolution)


@torch.no_grad()
def sdf_volume_coarse_to_fine(sdf_fn: SDFFn, z: torch.Tensor | None, resolution: int, extent: float,
                              coarse_resolution: int = 9, coarse_step: int | None = None, lipschitz: float = 1.0,
                              level: float = 0.0, chunk: int | None = None, packing: str = "auto"
                              ) -> tuple[np.ndarray, dict]:
    """SDF volumes of B shapes on `grid_points(resolution, extent)`, evaluated coarse to fine.

    sdf_fn(z, queries (B, Q, 3) float32) -> (B, Q); z (B, L), or None for one latent-free shape
    (then B = 1 and sdf_fn gets None). coarse_step: the first level's step (a power of two);
    default: the largest giving >= coarse_resolution nodes per axis. lipschitz: the assumed
    Lipschitz bound of the SDF (see the module docstring); level: the iso-level marching cubes
    will use. chunk: queries per network call, per shape with "pad" (default 4096) and in all
    with "ragged" (default `ROWS_PER_CALL`); larger calls spill the caches. packing: "ragged"
    (each query its own row, z gathered per query, no padding), "pad" ((B, Q, 3) calls padded
    to the longest list of the batch), see `_evaluate`, or "auto" (the default): ragged for
    per-shape vectors z (B, L), pad for larger per-shape conditions (the grid decoder's feature
    grids, which ragged calls would copy once per query).

    Returns (volumes (B, R, R, R) float32, stats) with stats: "evaluated" (B,) nodes evaluated
    per shape, "dense" R^3, "fraction" mean evaluated / dense, "queries_sent" (with padding),
    "calls" network calls, "levels" the steps used, "evaluated_mask" (B, R, R, R) bool.
    Exact nodes equal `sdf_volume_dense` values; the others carry a sign-correct stand-in.
    """
    R, B = int(resolution), _batch_size(z)
    if R < 2:
        raise ValueError(f"resolution must be >= 2, got {R}")
    step = coarse_step if coarse_step is not None else _auto_step(R, coarse_resolution)
    if step < 1 or step & (step - 1):
        raise ValueError(f"coarse_step must be a power of two, got {step}")
    if packing == "auto":
        packing = "ragged" if z is None or z.dim() == 2 else "pad"
    if packing not in ("pad", "ragged"):
        raise ValueError(f"packing must be auto, pad or ragged, got {packing!r}")
    chunk = int(chunk) if chunk is not None else (ROWS_PER_CALL if packing == "ragged" else 4096)
    if not lipschitz >= 0:  # 0 = refine on sign changes only (unsafe for thin parts); inf = dense
        raise ValueError(f"lipschitz must be >= 0, got {lipschitz}")
    pts_np, spacing = grid_points(R, extent)
    points = torch.from_numpy(pts_np).float()  # the same float32 coordinates as the dense grid
    if z is not None:
        points = points.to(z.device)
    values = np.full((B, R, R, R), np.nan, dtype=np.float32)
    done = np.zeros((B, R, R, R), dtype=bool)
    filled = np.zeros((B, R, R, R), dtype=bool)
    sent = calls = 0
    levels = []
    active = None  # (B, n, n, n) cells of the current level whose corners are needed
    while True:
        lat = _lattice(R, step)
        n = len(lat) - 1
        active = np.ones((B, n, n, n), dtype=bool) if active is None else _upsample(active, n)
        levels.append(step)
        # evaluate the corners of active cells not evaluated at a coarser level
        need = _cells_to_nodes(active)
        grid = np.ix_(lat, lat, lat)
        need &= ~done[(slice(None),) + grid]
        flat = []
        for b in range(B):
            a, i, j = np.nonzero(need[b])
            flat.append((lat[a] * R + lat[i]) * R + lat[j])
        if any(len(f) for f in flat):
            got, s_, c_ = _evaluate(sdf_fn, z, points, flat, chunk, packing)
            sent, calls = sent + s_, calls + c_
            for b in range(B):
                values[b].reshape(-1)[flat[b]] = got[b]
                done[b].reshape(-1)[flat[b]] = True
        if step == 1:
            break  # refined fine cubes: every corner is exact now
        corner = [c - level for c in _corners(values[(slice(None),) + grid])]  # NaN only off active cells
        lo, hi = np.minimum.reduce(corner), np.maximum.reduce(corner)
        mag = np.minimum.reduce([np.abs(c) for c in corner])
        margin = lipschitz * 0.5 * math.sqrt(3.0) * step * spacing
        with np.errstate(invalid="ignore"):
            # refine on a sign change (a corner exactly at the level counts), a small corner value,
            # or a non-finite value (NaN out of the network: let the fine grid show it as dense does)
            refine = active & (((lo <= 0) & (hi >= 0)) | (mag <= margin) | ~np.isfinite(mag))
        leaf = active & ~refine
        if leaf.any():
            # sign-correct stand-ins for the nodes of leaf cells: the cell each fine node belongs to
            cell = np.minimum(np.arange(R) // step, n - 1)
            sel = (slice(None), cell[:, None, None], cell[None, :, None], cell[None, None, :])
            stand_in = np.where(hi > 0, mag, -mag) + level  # all corners share the sign of hi here
            put = leaf[sel] & ~done & ~filled
            values[put] = stand_in[sel][put]
            filled |= put
        if not refine.any():
            break
        active, step = refine, step // 2
    if not (done | filled).all():  # the loop covers every node; a miss would be a bug
        raise AssertionError("coarse-to-fine left grid nodes without a value")
    evaluated = done.reshape(B, -1).sum(axis=1)
    stats = {"evaluated": evaluated, "dense": R ** 3, "fraction": float(evaluated.mean() / R ** 3),
             "queries_sent": int(sent), "calls": int(calls), "levels": levels, "evaluated_mask": done}
    return values, stats
