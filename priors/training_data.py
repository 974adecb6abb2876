"""Stage-1 training batches: cluttered (partial or full) object clouds, random rotations, SDF queries.

For each object: an input cloud (ray-cast partial views, or surface samples where
`data.objects.partial.occlusion` is false), cluttered EFEM-style, centred at its mean; the observed
input is that cloud rotated by random angles about its centre. SDF queries are expressed in the
same centred canonical frame, so f_G learns to complete the shape from where the points are.
"""
from __future__ import annotations

import numpy as np
import torch
from omegaconf import OmegaConf

from src.data.clutter import add_clutter, cylinder_crop_on_floor, mixture_cloud, structure_cloud, vertical_cut
from src.core.errors import GrabsError
from src.data.object_store import ObjectKey, ObjectSamples, ObjectStore
from src.data.partial_views import ViewRenderer, partial_point_cloud
from priors.rotation import random_angles, rotate
from priors.symmetry import turn_flags, yaw_symmetries


class PriorBatchSampler:
    """Draws batches from the objects of one split; object samples are cached in memory."""

    def __init__(self, data_cfg, prior_cfg, seed: int, split: str = "train", cache_dir=None,
                 n_objects_per_class: int | None = None):
        self.data_cfg, self.prior_cfg = data_cfg, prior_cfg
        self.store = ObjectStore(data_cfg, seed, cache_dir)
        n = n_objects_per_class if n_objects_per_class is not None else self.store.per_class[split]
        self.keys = [ObjectKey(c, split, i) for c in data_cfg.categories for i in range(n)]
        self._samples: dict[ObjectKey, ObjectSamples] = {}
        self._renderers: dict[ObjectKey, ViewRenderer] = {}
        self._turns: dict[ObjectKey, np.ndarray] = {}
        # multiplies the clutter probabilities (p_fragments, p_plane, p_holes, p_cut); the training loop
        # lowers it early on under `prior.clutter_warmup` (1 = the configured clutter, the paper's)
        self.clutter_strength = 1.0

    def clutter_config(self):
        """`data.objects.clutter` with its probabilities scaled by `clutter_strength`."""
        cfg = self.data_cfg.objects.clutter
        if self.clutter_strength >= 1.0:
            return cfg
        s = max(0.0, float(self.clutter_strength))
        return OmegaConf.merge(cfg, {k: s * float(cfg[k]) for k in ("p_fragments", "p_plane", "p_holes", "p_cut")})

    def samples(self, key: ObjectKey) -> ObjectSamples:
        if key not in self._samples:
            self._samples[key] = self.store.samples(key)
        return self._samples[key]

    def yaw_turns(self, key: ObjectKey) -> np.ndarray:
        """(4,) bool: the quarter turns that map the object onto itself (`priors.symmetry`, on up to
        5000 of its surface samples, as the evaluation measures them)."""
        if key not in self._turns:
            surface = self.samples(key).surface
            self._turns[key] = turn_flags(yaw_symmetries(surface[:: max(1, len(surface) // 5000)]))
        return self._turns[key]

    def input_cloud(self, key: ObjectKey, rng: np.random.Generator, clutter: bool = True,
                    cut_keep: tuple[float, float] | None = None):
        """One canonical input cloud (N, 3) and its is-object mask (N,); with `cut_keep`, only the
        side of a vertical plane holding U(cut_keep) of the object, then clutter without further cuts."""
        pc, n = self.data_cfg.objects.partial, int(self.prior_cfg.encoder.n_points)
        s = self.samples(key)
        if pc.occlusion:
            if key not in self._renderers:
                self._renderers[key] = ViewRenderer(s.mesh_vertices, s.mesh_faces)
            cloud = partial_point_cloud(self._renderers[key], rng, n, int(pc.min_views), int(pc.max_views),
                                        int(pc.image_size), float(pc.fov_deg), tuple(pc.distance))
        else:
            cloud = s.surface[rng.choice(len(s.surface), n, replace=False)]
        clutter_cfg = self.clutter_config()
        if cut_keep is not None:
            cloud = vertical_cut(cloud, rng, cut_keep)
            clutter_cfg = OmegaConf.merge(clutter_cfg, {"p_cut": 0.0})
        if not clutter:
            return cloud.astype(np.float32), np.ones(n, dtype=bool)
        others = [self.samples(self.keys[int(i)]).surface for i in rng.choice(len(self.keys), 2)]
        return add_clutter(cloud, rng, others, clutter_cfg)

    def queries(self, key: ObjectKey, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
        """SDF queries (Q, 3) and values (Q,) in the canonical frame: near-surface and uniform."""
        sl, s = self.prior_cfg.sdf_loss, self.samples(key)
        q = int(sl.n_queries)
        n_near = int(round(q * float(sl.near_fraction)))
        i = rng.choice(len(s.near_points), n_near, replace=len(s.near_points) < n_near)
        j = rng.choice(len(s.uniform_points), q - n_near, replace=len(s.uniform_points) < q - n_near)
        return (np.concatenate([s.near_points[i], s.uniform_points[j]]),
                np.concatenate([s.near_sdf[i], s.uniform_sdf[j]]))

    def batch(self, b: int, rng: np.random.Generator, generator: torch.Generator, with_sdf: bool = True,
              negatives: bool | None = None) -> dict:
        """A batch dict: observed (B, N, 3), canonical (B, N, 3), angles (B, 3), is_object (B, N),
        with `with_sdf` queries (B, Q, 3), sdf (B, Q), both centred like the inputs, and under
        `prior.orientation.symmetric_loss` yaw_turns (B, 4) (room structure: turn 0 only).
        `negatives` (default: `with_sdf`, i.e. f_G's batches, not f_R's) admits `prior.negatives`."""
        keys = [self.keys[int(i)] for i in rng.choice(len(self.keys), b)]
        neg = self.prior_cfg.negatives
        admitted = with_sdf if negatives is None else negatives
        p_structure = float(neg.p) if admitted else 0.0
        partial_cfg = neg.partial
        mixture_cfg = neg.mixture
        floor_cfg = neg.on_floor
        p_partial = float(partial_cfg.p) if admitted else 0.0
        p_mixture = float(mixture_cfg.p) if admitted else 0.0
        p_on_floor = float(floor_cfg.p) if admitted else 0.0
        if p_on_floor > 0 and not (0.0 < min(floor_cfg.keep) <= max(floor_cfg.keep) <= 1.0
                                   and 0.0 <= min(floor_cfg.floor_share) <= max(floor_cfg.floor_share) < 1.0):
            raise GrabsError("prior.negatives.on_floor needs 0 < keep <= 1 and 0 <= floor_share < 1, got "
                             f"keep {list(floor_cfg.keep)}, floor_share {list(floor_cfg.floor_share)}")
        if p_mixture > 0 and not 0.5 < float(mixture_cfg.max_share) <= 1.0:
            raise GrabsError(f"prior.negatives.mixture.max_share must lie in (0.5, 1], got {mixture_cfg.max_share}")
        symmetric = bool(self.prior_cfg.orientation.symmetric_loss)
        clouds, masks, queries, sdfs, turns = [], [], [], [], []
        for key in keys:
            # our option (p 0 = the paper, and no draw): a sample of room structure only, whose
            # target is "no surface anywhere" (every query at +empty_sdf), so a floor or a wall
            # alone decodes to nothing and fails the verdict
            structure = p_structure > 0 and rng.random() < p_structure
            # our option (p 0 = the paper, and no draw): part of an object, the side of a vertical
            # cut keeping U(partial.keep) of it, with the same "no surface" target, so a container
            # that cuts an object through fails the verdict instead of being completed into it
            partial = not structure and p_partial > 0 and rng.random() < p_partial
            # our option (p 0 = the paper, and no draw): pieces of 2-3 objects side by side, none
            # holding more than mixture.max_share of the points, with the same target
            mixture = not (structure or partial) and p_mixture > 0 and rng.random() < p_mixture
            # our option (p 0 = the paper, and no draw): a cylinder over part of an object and the
            # floor around it, as a container placed off-centre sees it, with the same target
            on_floor = not (structure or partial or mixture) and p_on_floor > 0 and rng.random() < p_on_floor
            if on_floor:
                cloud = cylinder_crop_on_floor(self.samples(key).surface, rng, int(self.prior_cfg.encoder.n_points),
                                               tuple(floor_cfg.keep), tuple(floor_cfg.radius), tuple(floor_cfg.floor_share),
                                               float(self.data_cfg.objects.clutter.noise_std), float(floor_cfg.p_wall),
                                               float(self.data_cfg.rooms.wall_height))
                is_object = np.zeros(len(cloud), dtype=bool)
            elif mixture:
                others = [self.samples(self.keys[int(i)]).surface for i in rng.choice(len(self.keys), int(rng.integers(1, 3)))]
                cloud, _ = mixture_cloud([self.samples(key).surface, *others], rng, int(self.prior_cfg.encoder.n_points),
                                      float(mixture_cfg.max_share), tuple(mixture_cfg.scale),
                                      float(self.data_cfg.objects.clutter.noise_std))
                is_object = np.zeros(len(cloud), dtype=bool)
            elif partial:
                cloud, _ = self.input_cloud(key, rng, cut_keep=tuple(partial_cfg.keep))
                is_object = np.zeros(len(cloud), dtype=bool)
            elif structure:
                cloud = structure_cloud(rng, int(self.prior_cfg.encoder.n_points), tuple(neg.size),
                                        float(neg.wall_height), float(self.data_cfg.objects.clutter.noise_std))
                is_object = np.zeros(len(cloud), dtype=bool)
            else:
                cloud, is_object = self.input_cloud(key, rng)
            centre = cloud.mean(axis=0)
            empty_target = structure or partial or mixture or on_floor   # every negative kind: no surface
            if symmetric:                      # measured once per object, only when the loss reads them
                # the object's symmetric turns hold for a part of it (partial), not once floor,
                # walls or other objects are beside it
                whole_frame = empty_target and not partial
                turns.append(np.array([True, False, False, False]) if whole_frame else self.yaw_turns(key))
            clouds.append(cloud - centre)
            masks.append(is_object)
            if with_sdf:
                q, d = self.queries(key, rng)
                queries.append(q - centre)
                sdfs.append(np.full_like(d, float(neg.empty_sdf)) if empty_target else d)
        canonical = torch.from_numpy(np.stack(clouds)).float()
        angles = random_angles(b, generator, float(self.prior_cfg.orientation.max_tilt_deg))
        out = {"observed": rotate(canonical, angles), "canonical": canonical, "angles": angles,
               "is_object": torch.from_numpy(np.stack(masks))}
        if symmetric:
            out["yaw_turns"] = torch.from_numpy(np.stack(turns))
        if with_sdf:
            out["queries"] = torch.from_numpy(np.stack(queries)).float()
            out["sdf"] = torch.from_numpy(np.stack(sdfs)).float()
        return out
