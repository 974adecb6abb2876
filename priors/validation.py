"""The verdict measured during training: a fixed, seeded validation set and its scores.

The set is drawn once from the validation split (objects and rooms the prior never trains on):
`objects_per_class` cluttered object clouds per class, each rotated by known random angles, and
`non_objects_per_kind` sets of every non-object kind (`priors/non_objects.py`), each turned by a
random yaw. `measure` runs f_R and the objectness verdict on all of them and returns the numbers the
Stage-1 targets are stated in (verdict AUC, accept rates, median yaw error, plain and up to symmetry), so training can log
learning curves on the target itself rather than on the SDF loss.

Beside them, f_G's SDF on the clean canonical surface of the same objects, against their exact SDF
at the training queries: the near-surface L1 next to the L1 of predicting 0 everywhere (a field
that only knows where the surface band is gets close to that), and the share of near-surface and
uniform queries on the wrong side of the surface. A decoder that never predicts an inside has a
near-surface sign error near the share of inside queries and draws surfaces where it pleases.
"""
from __future__ import annotations

import math

import numpy as np
import torch

from priors.evaluation import verdict_auc, without_cut
from priors.symmetry import symmetric_yaw_error, yaw_matrix, yaw_symmetries
from priors.non_objects import NON_OBJECT_KINDS, non_object
from priors.objectness import ObjectnessJudge
from priors.rotation import random_angles, rotate, wrap_angle
from priors.training_data import PriorBatchSampler
from priors.verdict_settings import VerdictSettings
from src.data.object_store import ObjectKey
from src.core.device import module_device, to_numpy
from src.core.seeding import derive_seed


class VerdictValidation:
    """Fixed clouds of `split`: objects (C*n, N, 3) observed, their true angles, and non-objects."""

    def __init__(self, data_cfg, prior_cfg, seed: int, objects_per_class: int, non_objects_per_kind: int,
                 cache_dir=None, split: str = "val"):
        self.settings = VerdictSettings.from_config(prior_cfg, data_cfg)   # the prior's own: no reward checks
        data_cfg = without_cut(data_cfg)
        sampler = PriorBatchSampler(data_cfg, prior_cfg, seed, split, cache_dir, n_objects_per_class=objects_per_class)
        rng = np.random.default_rng(derive_seed(seed, "prior-validation", split))
        gen = torch.Generator().manual_seed(derive_seed(seed, "prior-validation-torch", split))
        n_points = int(prior_cfg.encoder.n_points)
        self.classes, observed, angles = [], [], []
        for category in data_cfg.categories:
            for i in range(objects_per_class):
                cloud, _ = sampler.input_cloud(ObjectKey(str(category), split, i), rng)
                a = random_angles(1, gen, float(prior_cfg.orientation.max_tilt_deg))
                observed.append(rotate(torch.from_numpy(cloud - cloud.mean(0)).float()[None], a)[0])
                angles.append(a[0])
                self.classes.append(str(category))
        self.observed, self.angles = torch.stack(observed), torch.stack(angles)  # (M, N, 3), (M, 3)
        self.kinds, non = [], []
        for kind in NON_OBJECT_KINDS:
            for i in range(non_objects_per_kind):
                pts = non_object(kind, sampler.store, data_cfg, sampler.keys, rng, n_points, i, split)
                non.append((pts @ yaw_matrix(rng.uniform(-math.pi, math.pi)).T).astype(np.float32))
                self.kinds.append(kind)
        self.non_objects = np.stack(non)                                          # (K, N, 3)
        rng = np.random.default_rng(derive_seed(seed, "prior-validation-sdf", split))  # its own stream
        clean, queries, sdf = [], [], []
        self.turns: list[list[float]] = []     # per object: the yaw turns that map it onto itself
        for category in data_cfg.categories:
            for i in range(objects_per_class):
                key = ObjectKey(str(category), split, i)
                cloud, _ = sampler.input_cloud(key, rng, clutter=False)
                q, d = sampler.queries(key, rng)
                clean.append(cloud - cloud.mean(0))
                surface = sampler.samples(key).surface
                self.turns.append(yaw_symmetries(surface[:: max(1, len(surface) // 5000)]))
                queries.append(q - cloud.mean(0))
                sdf.append(d)
        self.clean = torch.from_numpy(np.stack(clean)).float()                    # (M, N, 3) canonical
        self.queries, self.sdf = torch.from_numpy(np.stack(queries)).float(), torch.from_numpy(np.stack(sdf)).float()
        self.n_near = int(round(self.sdf.shape[1] * float(prior_cfg.sdf_loss.near_fraction)))

    @torch.no_grad()
    def measure(self, orientation, shape_prior, diffusion=None, latent_reference=None) -> dict:
        """Verdict AUC, accept rates (overall and per non-object kind) and the median over classes of
        the median yaw error, for the given networks (put in eval mode and left there)."""
        orientation.eval()
        shape_prior.eval()
        judge = ObjectnessJudge(orientation, shape_prior, self.settings, diffusion, latent_reference)
        judge.service.seed = 0
        valid_obj = np.ones(self.observed.shape[:2], dtype=bool)
        obj = judge.service.score(self.observed.numpy(), valid_obj)
        non = judge.service.score(self.non_objects, np.ones(self.non_objects.shape[:2], dtype=bool))
        classes, kinds = np.array(self.classes), np.array(self.kinds)
        out = {"verdict_auc": verdict_auc(obj.chamfer.tolist(), non.chamfer.tolist()),
               "objects_accept_rate": float(np.mean([obj.positive[classes == c].mean() for c in dict.fromkeys(self.classes)])),
               "non_objects_accept_rate": float(np.mean([non.positive[kinds == k].mean() for k in NON_OBJECT_KINDS])),
               **self.measure_orientation(orientation)}
        out.update({f"accept_{k}": float(non.positive[kinds == k].mean()) for k in NON_OBJECT_KINDS})
        out.update(self.sdf_errors(shape_prior))
        return out

    @torch.no_grad()
    def measure_orientation(self, orientation) -> dict:
        """f_R alone (put in eval mode and left there): the median over classes of the median yaw
        error, plain and up to each object's symmetric turns, and the worst class's symmetric one."""
        orientation.eval()
        pred = to_numpy(orientation(self.observed.to(module_device(orientation))))
        error = to_numpy(wrap_angle(torch.from_numpy(pred[:, 0]) - self.angles[:, 0]))
        yaw = np.degrees(np.abs(error))
        sym = np.degrees([symmetric_yaw_error(float(e), t) for e, t in zip(error, self.turns)])
        classes = np.array(self.classes)
        per_class = [(np.median(yaw[classes == c]), np.median(sym[classes == c])) for c in dict.fromkeys(self.classes)]
        return {"median_of_class_median_yaw_deg": float(np.median([p[0] for p in per_class])),
                "median_of_class_median_yaw_symmetric_deg": float(np.median([p[1] for p in per_class])),
                "max_class_median_yaw_symmetric_deg": float(max(p[1] for p in per_class))}

    @torch.no_grad()
    def sdf_errors(self, shape_prior) -> dict:
        """f_G's SDF on the clean canonical objects against the exact one (see the module docstring)."""
        device = module_device(shape_prior)
        pred = shape_prior.sdf(shape_prior.latent(self.clean.to(device)), self.queries.to(device)).to(self.sdf.device)
        near, far = slice(0, self.n_near), slice(self.n_near, None)
        wrong = (pred < 0) != (self.sdf < 0)
        return {"sdf_near_l1": float((pred[:, near] - self.sdf[:, near]).abs().mean()),
                "sdf_near_l1_of_zero": float(self.sdf[:, near].abs().mean()),
                "sdf_near_sign_error": float(wrong[:, near].float().mean()),
                "sdf_uniform_sign_error": float(wrong[:, far].float().mean())}
