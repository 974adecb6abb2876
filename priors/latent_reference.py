"""Latent typicality: is a candidate's latent code near the codes of real single objects?

Our option beside the paper's Chamfer test (`prior.objectness.latent_check`, off by default). A
surface-fitting decoder reconstructs a floor patch as well as a chair, so the Chamfer test alone
can accept planes; their latent codes, however, lie away from those of objects (measured on the
quick prior: mean 5-NN distance 6.5 for floor/wall crops against 4.4 for held-out objects).

The reference set is the candidate latents of training objects (single objects only, the prior's
own training data, never scene labels), produced by exactly the verdict's steps on cluttered,
partial, rotated inputs. A candidate is typical when its mean distance to its k nearest reference
codes is at most the `quantile` of the same statistic over the reference set (leave-one-out).
scikit-learn's NearestNeighbors does the fit-time search; at scoring time one `torch.cdist`
against a few hundred codes is cheaper than building a tree per call.
"""
from __future__ import annotations

import numpy as np
import torch
from sklearn.neighbors import NearestNeighbors

from src.core.device import to_numpy
from src.core.errors import GrabsError


class LatentReference:
    """Reference codes (N, L) with a typicality threshold on the mean k-NN distance."""

    def __init__(self, latents: np.ndarray, k: int, threshold: float):
        latents = np.asarray(latents, dtype=np.float32)
        if latents.ndim != 2 or len(latents) <= k or not np.isfinite(latents).all():
            raise GrabsError(f"latent reference needs more than k={k} finite codes (N, L), got shape {latents.shape}")
        self.latents, self.k, self.threshold = torch.from_numpy(latents), int(k), float(threshold)

    @classmethod
    def fit(cls, latents: np.ndarray, k: int = 5, quantile: float = 0.95) -> "LatentReference":
        """Threshold = `quantile` of each reference code's mean distance to its k nearest others."""
        latents = np.asarray(latents, dtype=np.float32)
        if latents.ndim != 2 or len(latents) <= k:
            raise GrabsError(f"latent reference needs more than k={k} codes, got {len(latents)}")
        dist, _ = NearestNeighbors(n_neighbors=k + 1).fit(latents).kneighbors(latents)
        return cls(latents, k, float(np.quantile(dist[:, 1:].mean(1), quantile)))

    def distance(self, z: torch.Tensor) -> np.ndarray:
        """z (B, L) -> (B,) mean distance to the k nearest reference codes."""
        if z.shape[-1] != self.latents.shape[1]:
            raise GrabsError(f"latent reference has codes of size {self.latents.shape[1]}, the prior gives {z.shape[-1]}")
        d = torch.cdist(z.float().to(self.latents.device), self.latents)  # the reference stays on the CPU
        return d.topk(self.k, dim=1, largest=False).values.mean(1).numpy()

    def typical(self, z: torch.Tensor) -> tuple[np.ndarray, np.ndarray]:
        """z (B, L) -> (typical (B,) bool, distance (B,))."""
        d = self.distance(z)
        return d <= self.threshold, d

    def state_dict(self) -> dict:
        return {"latents": self.latents.clone(), "k": self.k, "threshold": self.threshold}  # a tensor: bundles stay weights-only

    @classmethod
    def from_state_dict(cls, state: dict) -> "LatentReference":
        try:
            return cls(state["latents"], int(state["k"]), float(state["threshold"]))
        except (KeyError, TypeError) as exc:
            raise GrabsError(f"latent reference in the bundle is malformed ({exc})") from None


@torch.no_grad()
def fit_reference(service, sampler, objects_per_class: int, seed: int, max_tilt_deg: float, k: int = 5,
                  quantile: float = 0.95, batch: int = 16) -> LatentReference:
    """Candidate latents of the first `objects_per_class` training objects of each class (one
    cluttered, partial, randomly rotated input each, seeded) through `service` (a `PriorService`
    without a reference), then `LatentReference.fit`."""
    from priors.rotation import random_angles, rotate
    from src.data.object_store import ObjectKey
    from src.core.seeding import derive_seed

    rng = np.random.default_rng(derive_seed(seed, "prior", "latent-reference"))
    gen = torch.Generator().manual_seed(derive_seed(seed, "prior-torch", "latent-reference"))
    n = min(int(objects_per_class), int(sampler.store.per_class["train"]))
    keys = [ObjectKey(str(c), "train", i) for c in sampler.data_cfg.categories for i in range(n)]
    codes = []
    for lo in range(0, len(keys), batch):
        clouds = [sampler.input_cloud(key, rng)[0] for key in keys[lo:lo + batch]]
        x = torch.from_numpy(np.stack([c - c.mean(0) for c in clouds])).float()
        observed = rotate(x, random_angles(len(clouds), gen, max_tilt_deg))
        codes.append(service.candidate_latents(observed, torch.ones(observed.shape[:2], dtype=torch.bool)))
    return LatentReference.fit(to_numpy(torch.cat(codes)), k, quantile)
