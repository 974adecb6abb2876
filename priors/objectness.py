"""The objectness verdict of the frozen prior on one point set (docs/design.md §2, steps 1-4).

1. f_R on the centred points -> angles; canonicalise.  2. f_G: encode, SDF at the points (with
optional re-weighting rounds that re-encode the points the shape explains).  3. candidate mask
|sdf| < δ_d.  4. encode the candidate, reconstruct by marching cubes, two-sided Chamfer between
candidate and surface < δ_c -> positive (with `prior.objectness.latent_check`, our option, the
candidate's latent must also be typical of single objects: `priors/latent_reference.py`). The
steps are defined once, in the batched priors service (`priors/service.py`); this single-set
form, used to judge the prior itself, is that service with a batch of one.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch

from priors.diffusion import LatentDiffusion
from priors.orientation import OrientationNet
from priors.service import PriorService
from priors.shape_prior import ShapePrior
from priors.verdict_settings import VerdictSettings


@dataclass
class Verdict:
    positive: bool
    chamfer: float          # inf when there was nothing to reconstruct
    mask: np.ndarray        # (N,) bool candidate points
    score: float            # 10 - chamfer for positives
    typicality: float = float("nan")  # mean k-NN distance of the candidate latent to the latent reference (nan: none)


class ObjectnessJudge:
    """The verdict on one point set: the priors service with a batch of one."""

    def __init__(self, orientation: OrientationNet, prior: ShapePrior, settings: VerdictSettings,
                 diffusion: LatentDiffusion | None = None, latent_reference=None, latent_gate: bool = True):
        self.service = PriorService(orientation, prior, settings, diffusion=diffusion, latent_reference=latent_reference,
                                    latent_gate=latent_gate)

    def latent(self, points: torch.Tensor, seed: int = 0) -> torch.Tensor:
        """Canonical centred points (1, M, 3) -> z (1, L), as the verdict encodes them."""
        self.service.seed = int(seed)
        return self.service.latent(points, torch.ones(points.shape[:2], dtype=torch.bool))

    def __call__(self, points: np.ndarray, seed: int = 0) -> Verdict:
        """points (N, 3) in scene units (objects of unit size) -> Verdict; `seed` drives the
        diffusion sample and the surface sampling."""
        points = np.asarray(points, dtype=np.float32)
        self.service.seed = int(seed)
        s = self.service.score(points[None], np.ones((1, len(points)), dtype=bool))
        return Verdict(bool(s.positive[0]), float(s.chamfer[0]), s.mask[0], float(s.score[0]), float(s.typicality[0]))
