"""The objectness verdict of the frozen prior on one point set (DESIGN §2 reward steps 1-4).

1. f_R on the centred points -> angles; canonicalise.  2. f_G: encode, SDF at the points (with
optional re-weighting rounds that re-encode the points the shape explains).  3. candidate mask
|sdf| < δ_d.  4. encode the candidate, reconstruct by marching cubes, two-sided Chamfer between
candidate and surface < δ_c -> positive. The batched, cached version for the RL reward is the
priors service; this single-set form judges the prior itself.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch

from priors.diffusion import LatentDiffusion
from priors.orientation import OrientationNet
from priors.reconstruction import chamfer_distance, reconstruct_surface
from priors.rotation import canonicalise
from priors.shape_prior import ShapePrior

REWEIGHT_ROUNDS = ((5.0, 0.2), (20.0, 0.15))  # (sharpness, weight cut) of the authors' two rounds


@dataclass
class Verdict:
    positive: bool
    chamfer: float          # inf when there was nothing to reconstruct
    mask: np.ndarray        # (N,) bool candidate points
    score: float            # 10 - chamfer for positives


class ObjectnessJudge:
    def __init__(self, orientation: OrientationNet, prior: ShapePrior, sdf_threshold: float, chamfer_threshold: float,
                 grid_resolution: int, grid_extent: float, n_surface_samples: int, reweight_rounds: bool = True,
                 min_candidate_points: int = 50, diffusion: LatentDiffusion | None = None, ddim_steps: int = 20):
        self.orientation, self.prior, self.diffusion = orientation.eval(), prior.eval(), diffusion
        self.sdf_threshold, self.chamfer_threshold = sdf_threshold, chamfer_threshold
        self.grid_resolution, self.grid_extent, self.n_surface_samples = grid_resolution, grid_extent, n_surface_samples
        self.reweight_rounds, self.min_candidate_points, self.ddim_steps = reweight_rounds, min_candidate_points, ddim_steps

    @classmethod
    def from_config(cls, orientation, prior, prior_cfg, chamfer_threshold: float, diffusion=None) -> "ObjectnessJudge":
        o, m = prior_cfg.objectness, prior_cfg.mesh
        return cls(orientation, prior, float(o.sdf_threshold), float(chamfer_threshold), int(m.grid_resolution),
                   float(m.grid_extent), int(m.n_surface_samples), bool(o.reweight_rounds), int(o.min_candidate_points),
                   diffusion, int(prior_cfg.diffusion.ddim_steps))

    def _latent(self, pts: torch.Tensor, seed: int) -> torch.Tensor:
        """pts (1, M, 3) canonical, centred -> z (1, L): mu of the VAE/AE, or a DDIM sample."""
        if self.diffusion is not None:
            return self.diffusion.sample(pts, self.ddim_steps, generator=torch.Generator().manual_seed(seed))
        return self.prior.latent(pts)

    @torch.no_grad()
    def __call__(self, points: np.ndarray, seed: int = 0) -> Verdict:
        """points (N, 3) in scene units (objects of unit size) -> Verdict."""
        x = torch.from_numpy(np.asarray(points, dtype=np.float32))[None]
        x = x - x.mean(dim=1, keepdim=True)
        can = canonicalise(x, self.orientation(x))                          # (1, N, 3)
        keep = torch.ones(x.shape[1], dtype=torch.bool)
        rounds = REWEIGHT_ROUNDS if self.reweight_rounds else ()
        for sharpness, cut in ((None, None), *rounds):
            if sharpness is not None:
                keep = torch.exp(-sharpness * sdf.abs()) > cut
                if int(keep.sum()) < self.min_candidate_points:
                    break
            sub = can[:, keep]
            centre = sub.mean(dim=1, keepdim=True)
            sdf = self.prior.sdf(self._latent(sub - centre, seed), can - centre)[0]  # (N,)
        mask = (sdf.abs() < self.sdf_threshold).numpy()
        if mask.sum() < self.min_candidate_points:
            return Verdict(False, float("inf"), mask, 0.0)
        cand = can[:, torch.from_numpy(mask)]
        cand = cand - cand.mean(dim=1, keepdim=True)
        surface = reconstruct_surface(self.prior, self._latent(cand, seed)[0], self.grid_resolution, self.grid_extent,
                                      self.n_surface_samples, seed)
        if surface is None:
            return Verdict(False, float("inf"), mask, 0.0)
        cd = chamfer_distance(cand[0].numpy(), surface)
        positive = cd < self.chamfer_threshold
        return Verdict(bool(positive), cd, mask, 10.0 - cd if positive else 0.0)
