"""The priors service: the frozen f_R and f_G scoring whole batches of containers (the RL reward).

Service boundary. The reward transform only calls

    service.score(points (B, K, 3), valid (B, K), scene_id=None, states=None, superpoints=None,
                  point_index=None) -> ContainerScores(positive (B,), chamfer (B,), mask (B, K), score (B,),
                                                         typicality (B,))

so any object with that method (this in-process `PriorService`, the ground-truth `OraclePrior`
for diagnostics, or a client of a remote service) can stand behind it. `states` (B, 3) are the
containers' (C_x, C_y, C_d); with a `scene_id` they key the verdict cache, and the side check (our
option) reads their radius C_d: the points are then relative to (C_x, C_y, floor), as the env passes them.

Steps per container (docs/design.md §2), all batched: centre the valid
points -> f_R -> canonicalise -> f_G encodes and queries the SDF at the points, with the authors'
two re-weighting rounds (re-encode the points the shape explains) -> candidate |sdf| < δ_d ->
optional superpoint vote, size checks and [our options] cap, side, flatness and split checks (every
setting in one `VerdictSettings`, priors/verdict_settings.py) -> encode the candidate -> [our option:
its latent must be typical of single objects, `priors/latent_reference.py`] -> SDF volume on the exact
grid (coarse-to-fine, only for candidates that passed the cheap checks) -> marching cubes -> dense
surface samples -> two-sided Chamfer < δ_c: positive. Empty, tiny (< min points) and non-finite
containers are negative without touching the networks. The service gives verdicts, not rewards:
the env's reward transform turns them into `rl.reward.positive` / `negative`.
"""
from __future__ import annotations

import time
from contextlib import contextmanager
from dataclasses import dataclass

import numpy as np
import torch
import trimesh

from priors.coarse_to_fine import ROWS_PER_CALL, sdf_volume_coarse_to_fine, sdf_volume_dense
from priors.latent_reference import LatentReference
from src.geometry.pieces import second_piece_share
from src.geometry.chamfer import chamfer_distance
from priors.rotation import canonicalise
from priors.side_cut import side_share
from priors.verdict_cache import VerdictCache
from priors.verdict_settings import VerdictSettings
from src.core.device import module_device, to_numpy
from src.core.errors import GrabsError
from src.geometry.mesh_extraction import mesh_from_volume

MASK_SCORE_OFFSET = 10.0  # a positive's mask score is 10 - Chamfer (the paper's)
REWEIGHT_ROUNDS = ((5.0, 0.2), (20.0, 0.15))  # (sharpness, weight cut) of the authors' two rounds
VERDICT_STEPS = ("orientation", "encoder", "sdf_points", "grid", "surface")   # the timed steps of a verdict


@dataclass
class ContainerScores:
    """Verdicts of B containers over K (padded) points each."""

    positive: np.ndarray  # (B,) bool
    chamfer: np.ndarray   # (B,) float32, inf where nothing was reconstructed
    mask: np.ndarray      # (B, K) bool candidate points (never padding)
    score: np.ndarray     # (B,) float32, 10 - chamfer for positives, 0 otherwise
    typicality: np.ndarray  # (B,) float32, the candidate latent's mean k-NN distance to the latent
                            # reference (nan where not measured: no candidate or no latent check)

    @classmethod
    def negative(cls, b: int, k: int) -> "ContainerScores":
        return cls(np.zeros(b, bool), np.full(b, np.inf, np.float32),
                   np.zeros((b, k), bool), np.zeros(b, np.float32), np.full(b, np.nan, np.float32))

    def row(self, i: int) -> tuple:
        return self.positive[i], self.chamfer[i], self.mask[i], self.score[i], self.typicality[i]


def _masked_mean(x: torch.Tensor, m: torch.Tensor) -> torch.Tensor:
    """x (B, K, 3), m (B, K) bool -> (B, 1, 3) mean over the masked points."""
    w = m.unsqueeze(-1).to(x.dtype)
    return (x * w).sum(1, keepdim=True) / w.sum(1, keepdim=True).clamp_min(1.0)


def superpoint_vote(mask: np.ndarray, valid: np.ndarray, superpoints: np.ndarray) -> np.ndarray:
    """A superpoint joins the mask when more than half of its (valid) container points are in it.
    mask, valid (K,) bool, superpoints (K,) int -> (K,) bool."""
    out = np.zeros_like(mask)
    ids, inv = np.unique(superpoints[valid], return_inverse=True)
    inside = np.bincount(inv, weights=mask[valid].astype(float), minlength=len(ids))
    total = np.bincount(inv, minlength=len(ids))
    out[valid] = (inside / total)[inv] > 0.5
    return out


class PriorService:
    """In-process service over frozen networks; see the module docstring for the interface."""

    def __init__(self, orientation, prior, settings: VerdictSettings, *, diffusion=None,
                 latent_reference: LatentReference | None = None, latent_gate: bool = True,
                 coarse_to_fine: bool = True, lipschitz: float = 2.0, cache: VerdictCache | None = None, seed: int = 0):
        """`settings`: the verdict and every check (`priors/verdict_settings.py`); the rest are the
        engine's: the networks, the coarse-to-fine grid (`prior.service`), the cache and the seed."""
        self.orientation, self.prior = orientation.eval(), prior.eval()
        self.diffusion = None if diffusion is None else diffusion.eval()
        self.settings = settings
        self.rounds = REWEIGHT_ROUNDS if settings.reweight_rounds else ()
        self.coarse_to_fine, self.lipschitz = bool(coarse_to_fine), float(lipschitz)
        self.cache, self.seed = cache, int(seed)
        # our option: candidates must also have a typical latent. latent_gate=False only measures
        # `typicality` (every candidate is reconstructed, positives are the paper's), so one pass
        # can report the verdict with and without the check (evaluation)
        self.latent_reference, self.latent_gate = latent_reference, bool(latent_gate)
        self.reconstructions = 0  # marching-cubes reconstructions run (for the benchmark)
        # wall seconds per step, summed over calls (for the benchmark's breakdown): orientation
        # (f_R + canonicalise), encoder (f_G latents), sdf_points (the decoder at the container
        # points), grid (SDF volumes), surface (marching cubes, samples, Chamfer)
        self.stage_seconds = {k: 0.0 for k in VERDICT_STEPS}

    @classmethod
    def from_bundle(cls, bundle: dict, settings: VerdictSettings | None = None, service_cfg=None,
                    cache: VerdictCache | None = None, **options) -> "PriorService":
        """From `load_prior_bundle(...)`: the verdict `settings` (default: the bundle's own), the
        engine options of `prior.service` and any further keyword `options` of the constructor."""
        kwargs = dict(diffusion=bundle.get("diffusion"), seed=int(bundle.get("seed", 0)),
                      latent_reference=bundle.get("latent_reference"))
        if service_cfg is not None:
            kwargs.update(coarse_to_fine=bool(service_cfg.coarse_to_fine), lipschitz=float(service_cfg.lipschitz))
        kwargs.update(options)
        return cls(bundle["orientation"], bundle["shape_prior"], settings or VerdictSettings.from_bundle(bundle),
                   cache=cache, **kwargs)

    @property
    def device(self) -> torch.device:
        """Where the networks are: container points move there, verdicts come back as numpy."""
        return module_device(self.prior)

    @contextmanager
    def _timed(self, stage: str):
        t0 = time.perf_counter()
        try:
            yield
        finally:
            self.stage_seconds[stage] += time.perf_counter() - t0

    # --- the interface -----------------------------------------------------------------------
    @torch.no_grad()
    def score(self, points, valid, scene_id=None, states=None, superpoints=None, point_index=None) -> ContainerScores:
        """points (B, K, 3), valid (B, K) bool [, states (B, 3), superpoints (B, K) int: voted on with
        `settings.superpoint_vote`, else unused] -> ContainerScores.
        `point_index` (the points' scene indices) is part of the interface for the oracle; unused here."""
        return self.score_many([dict(points=points, valid=valid, scene_id=scene_id, states=states,
                                     superpoints=superpoints)])[0]

    @torch.no_grad()
    def score_many(self, requests: list[dict]) -> list[ContainerScores]:
        """Several `score` calls (their keyword arguments) in one: each request's cached verdicts are
        looked up, then the containers left of all requests go through the networks together (those
        of one K and with or without superpoints in one batch; a shape's verdict never depends on the
        shapes batched with it), and each request gets its own ContainerScores."""
        outs, groups = [], {}
        for r, req in enumerate(requests):
            points = torch.as_tensor(req["points"], dtype=torch.float32)
            valid = torch.as_tensor(req["valid"], dtype=torch.bool)
            if points.ndim != 3 or points.shape[-1] != 3 or valid.shape != points.shape[:2]:
                raise ValueError(f"points must be (B, K, 3) with valid (B, K), got {tuple(points.shape)} and {tuple(valid.shape)}")
            b, k = valid.shape
            out = ContainerScores.negative(b, k)
            scene_id, states = req.get("scene_id"), req.get("states")
            if self.settings.side_margin is not None and states is None:
                raise GrabsError("the side check (rl.reward.side) needs the containers' states (C_x, C_y, C_d)")
            use_cache = self.cache is not None and scene_id is not None and states is not None
            todo = []
            for i in range(b):
                hit = self.cache.get(scene_id, states[i]) if use_cache else None
                if hit is None:
                    todo.append(i)
                else:
                    self._set(out, i, hit)
            outs.append(out)
            sp = req.get("superpoints") if self.settings.superpoint_vote else None
            group = groups.setdefault((k, sp is None), [])
            group += [(r, i, points[i], valid[i], None if sp is None else np.asarray(sp)[i],
                       states[i] if use_cache else None, None if states is None else float(states[i][2]))
                      for i in todo]
        for (_, no_sp), rows in groups.items():
            if not rows:
                continue
            fresh = self._score_batch(torch.stack([x[2] for x in rows]), torch.stack([x[3] for x in rows]),
                                      None if no_sp else np.stack([x[4] for x in rows]), [x[6] for x in rows])
            for j, (r, i, *_, state, _radius) in enumerate(rows):
                self._set(outs[r], i, fresh.row(j))
                if state is not None:
                    self.cache.put(requests[r]["scene_id"], state, fresh.row(j))
        return outs

    @staticmethod
    def _set(out: ContainerScores, i: int, row: tuple) -> None:
        out.positive[i], out.chamfer[i], out.mask[i], out.score[i], out.typicality[i] = row

    # --- the steps ---------------------------------------------------------------------------
    def latent(self, x: torch.Tensor, m: torch.Tensor) -> torch.Tensor:
        """Canonical centred points (B, K, 3) with mask (B, K) -> z (B, L): mu, or a seeded DDIM sample."""
        with self._timed("encoder"):
            return self._latent(x.to(self.device), m.to(self.device))

    def _latent(self, x: torch.Tensor, m: torch.Tensor) -> torch.Tensor:
        if self.diffusion is None:
            return self.prior.latent(x, m)
        draw = torch.randn(self.diffusion.latent_dim, generator=torch.Generator().manual_seed(self.seed))
        noise = draw.expand(x.shape[0], -1)  # the same draw per row: batching never changes a result
        return self.diffusion.sample(x, self.settings.ddim_steps, valid=m, noise=noise)

    def _sdf_at_points(self, can: torch.Tensor, keep: torch.Tensor) -> torch.Tensor:
        """SDF (B, K) at all points, of the shape encoded from the `keep` points (centred on them)."""
        centre = _masked_mean(can, keep)
        q = can - centre
        z = self.latent(q, keep)
        with self._timed("sdf_points"):  # in calls of about ROWS_PER_CALL decoder rows (cache-sized)
            per_call = max(1, ROWS_PER_CALL // q.shape[1])
            return torch.cat([self.prior.sdf(z[i:i + per_call], q[i:i + per_call]) for i in range(0, len(q), per_call)])

    def _candidates(self, points: torch.Tensor, valid: torch.Tensor, superpoints, radius=None):
        """Steps 1-3 on usable rows: -> (rows (b',), mask (b', K) bool, ok (b',) bool candidates that pass
        the cheap checks, can (b', K, 3) canonical centred points). `radius` (B,): the containers' C_d
        for the side check (None: no containers, e.g. single objects; the check is skipped)."""
        s = self.settings
        finite = torch.isfinite(points).all(-1)
        usable = ((~finite & valid).sum(1) == 0) & (valid.sum(1) >= s.min_candidate_points)
        rows = torch.nonzero(usable).flatten()
        if len(rows) == 0:
            return rows, None, None, None
        v = valid[rows]
        pts = points[rows]                                                    # (b', K, 3) scene frame (host)
        vd = v.to(self.device)
        x = torch.where(vd.unsqueeze(-1), pts.to(self.device), 0.0)           # the networks' device from here
        x = self._scaled(x - _masked_mean(x, vd), vd)
        with self._timed("orientation"):
            can = canonicalise(x, self.orientation(x, vd))                    # (b', K, 3)
        keep = vd.clone()
        sdf = self._sdf_at_points(can, keep)
        active = torch.ones(len(rows), dtype=torch.bool, device=vd.device)
        for sharpness, cut in self.rounds:                                    # re-encode what the shape explains
            new_keep = vd & (torch.exp(-sharpness * sdf.abs()) > cut)
            active &= new_keep.sum(1) >= s.min_candidate_points              # a round that keeps too few stops
            if not active.any():
                break
            # rows whose kept points did not change would re-encode the same input: their SDF stands
            # (measured: about half the rows in the first round keep every point)
            a = torch.nonzero(active & (new_keep != keep).any(1)).flatten()
            if len(a):
                keep[a] = new_keep[a]
                sdf[a] = self._sdf_at_points(can[a], keep[a])
        mask = to_numpy(vd & (sdf.abs() < s.sdf_threshold))
        if superpoints is not None:
            sp = np.asarray(superpoints)[rows.numpy()]
            mask = np.stack([superpoint_vote(mask[j], v[j].numpy(), sp[j]) for j in range(len(rows))])
        ok = mask.sum(1) >= s.min_candidate_points
        if s.size_bounds is not None:
            ok &= self._size_ok(pts.numpy(), mask)
        if s.cut_height is not None or s.min_height is not None:
            z, m = pts[..., 2], torch.from_numpy(mask)
            top = torch.where(m, z, torch.tensor(-np.inf)).amax(1)
            bottom = torch.where(m, z, torch.tensor(np.inf)).amin(1)
            if s.cut_height is not None:
                ok &= (top < s.cut_height).numpy()
            if s.min_height is not None:
                ok &= (top - bottom >= s.min_height).numpy()
        if s.split_share is not None:
            xyz = pts.numpy()
            for j in np.flatnonzero(ok):
                ok[j] = second_piece_share(xyz[j][mask[j]], s.split_gap) < s.split_share
        if s.side_margin is not None and radius is not None:
            xyz, rad = pts.numpy(), [radius[i] for i in rows.tolist()]
            for j in np.flatnonzero(ok):
                ok[j] = side_share(xyz[j][mask[j]], rad[j], s.side_margin) < s.side_share
        return rows, mask, ok, can

    def _scaled(self, x: torch.Tensor, valid: torch.Tensor) -> torch.Tensor:
        """Centred points (B, K, 3) in scene units -> the networks' units (`input_scale`); the masks the
        verdict returns index points, so only its Chamfer is in these units."""
        scale = self.settings.input_scale
        if scale == "extent":
            big = torch.tensor(float("inf"), device=x.device)
            lo = torch.where(valid.unsqueeze(-1), x, big).amin(1)
            hi = torch.where(valid.unsqueeze(-1), x, -big).amax(1)
            side = (hi - lo).amax(-1).clamp_min(1e-6)                         # (B,) largest bbox side
            return torch.where(valid.unsqueeze(-1), x / side[:, None, None], 0.0)
        return x if scale == 1.0 else x * float(scale)

    @torch.no_grad()
    def candidate_latents(self, points, valid) -> torch.Tensor:
        """The latents (C, L) the verdict reconstructs from, for the containers (B, K, 3) with a
        candidate (C <= B): what the latent reference is fitted on."""
        points, valid = torch.as_tensor(points, dtype=torch.float32), torch.as_tensor(valid, dtype=torch.bool)
        rows, mask, ok, can = self._candidates(points, valid, None)
        if len(rows) == 0 or not ok.any():
            return torch.zeros(0, self.prior.latent_dim)
        m = torch.from_numpy(mask[ok]).to(can.device)
        c = can[torch.from_numpy(ok).to(can.device)]
        return self.latent(c - _masked_mean(c, m), m)

    def _score_batch(self, points: torch.Tensor, valid: torch.Tensor, superpoints, radius=None) -> ContainerScores:
        b, k = valid.shape
        out = ContainerScores.negative(b, k)
        rows, mask, ok, can = self._candidates(points, valid, superpoints, radius)
        if len(rows) == 0:
            return out
        for j, i in enumerate(rows.tolist()):
            out.mask[i] = mask[j]
        cand_rows = np.flatnonzero(ok)
        if len(cand_rows) == 0:
            return out
        m = torch.from_numpy(mask[cand_rows]).to(can.device)
        c = can[torch.from_numpy(cand_rows).to(can.device)]
        c = c - _masked_mean(c, m)
        z = self.latent(c, m)
        if self.latent_reference is not None:                                 # our option: typical latents only
            typical, dist = self.latent_reference.typical(z)
            out.typicality[rows[cand_rows].numpy()] = dist
            if self.latent_gate:                                              # atypical: negative, no reconstruction
                keep = np.flatnonzero(typical)
                sel = torch.from_numpy(keep).to(can.device)
                cand_rows, m, c, z = cand_rows[keep], m[sel], c[sel], z[sel]
                if len(cand_rows) == 0:
                    return out
        with self._timed("grid"):
            volumes = self.volumes(z)
        for j, (vol, r) in enumerate(zip(volumes, cand_rows)):
            with self._timed("surface"):
                cd = self._chamfer(to_numpy(c[j][m[j]]), vol)
            i = int(rows[r])
            out.chamfer[i] = cd
            if cd < self.settings.chamfer_threshold:
                out.positive[i], out.score[i] = True, MASK_SCORE_OFFSET - cd
        return out

    def _size_ok(self, pts: np.ndarray, mask: np.ndarray) -> np.ndarray:
        """Candidate sanity checks in scene units: horizontal spread within bounds, height below max."""
        min_spread, max_spread, max_height = self.settings.size_bounds
        ok = np.zeros(len(mask), bool)
        for j in range(len(mask)):
            if mask[j].sum() == 0:
                continue
            p = pts[j][mask[j]]
            extent = p.max(0) - p.min(0)
            spread = float(extent[:2].max())
            ok[j] = min_spread <= spread <= max_spread and extent[2] <= max_height
        return ok

    def volumes(self, z: torch.Tensor) -> np.ndarray:
        """SDF volumes (B, R, R, R) of latents z (B, L) on the exact marching-cubes grid."""
        # the grid passes each shape's decoder condition (B, width) instead of z: the latent's
        # share of the first layer is computed once per shape, not once per grid node
        # (a prior without that split, e.g. an analytic test prior, is queried with z itself)
        if hasattr(self.prior, "sdf_condition"):
            c, fn = self.prior.sdf_condition(z), self.prior.sdf_from_condition
        else:
            c, fn = z, self.prior.sdf
        r, e = self.settings.grid_resolution, self.settings.grid_extent
        if self.coarse_to_fine:
            return sdf_volume_coarse_to_fine(fn, c, r, e, lipschitz=self.lipschitz)[0]
        return sdf_volume_dense(fn, c, r, e)

    def _chamfer(self, cand: np.ndarray, volume: np.ndarray) -> float:
        """Two-sided Chamfer between candidate points (M, 3) and the surface of an SDF volume (inf: none)."""
        self.reconstructions += 1
        try:
            mesh = mesh_from_volume(volume, self.settings.grid_extent)
        except ValueError:
            return float("inf")
        if len(mesh.faces) == 0:
            return float("inf")
        surface, _ = trimesh.sample.sample_surface(mesh, self.settings.n_surface_samples, seed=self.seed)
        return chamfer_distance(cand, np.asarray(surface, dtype=np.float32))
