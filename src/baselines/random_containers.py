"""Ablation (3) "random containers": `n` cylinders per scene at random positions and lattice
radii, judged by the prior; the positives become pseudo masks for the segmentation branch."""
from __future__ import annotations

import shutil
from pathlib import Path

import numpy as np
import torch

from src.baselines.containers import score_cylinders
from src.data.scene import Scene
from src.core.mask_buffer import PseudoMaskBuffer
from src.core.seeding import derive_seed, make_rng


def random_cylinders(scene: Scene, n: int, rng: np.random.Generator, init_radius: float = 1.5,
                     min_radius: float = 0.15, ratio: float = 0.75) -> np.ndarray:
    """(n, 3) cylinders: centres at random scene points, radii init_radius * ratio^j on the action lattice."""
    levels = int(np.floor(np.log(min_radius / init_radius) / np.log(ratio))) + 1
    centres = scene.points[rng.integers(scene.num_points, size=n), :2]
    radii = init_radius * ratio ** rng.integers(0, levels, size=n)
    return np.c_[centres, radii].astype(np.float32)


def write_random_container_masks(service, scenes, buffer: PseudoMaskBuffer, n: int, n_points: int,
                                 max_height: float | None, seed: int, init_radius: float = 1.5,
                                 min_radius: float = 0.15, ratio: float = 0.75) -> dict:
    """Judge `n` random cylinders in every scene; positives go into the pseudo-mask `buffer` (flushed
    after each scene, its index as the entries' iteration). Returns counts."""
    judged = positives = kept = 0
    for index, scene in enumerate(scenes):
        rng = make_rng(seed, "random-containers", scene.scene_id)
        gen = torch.Generator().manual_seed(derive_seed(seed, "random-containers-slots", scene.scene_id))
        states = random_cylinders(scene, n, rng, init_radius, min_radius, ratio)
        for idx, score, positive in score_cylinders(service, scene, states, n_points, gen, max_height):
            judged += 1
            if positive and len(idx):
                positives += 1
                kept += buffer.add(scene.scene_id, scene.num_points, idx, score, index)
        buffer.flush()
    return {"containers": judged, "positives": positives, "masks_kept": kept}


def run_random_containers(cfg, run_dir, service=None) -> dict:
    """`python -m src.train random_masks`: `baselines.random_containers.per_scene` cylinders per
    training scene -> `<run_dir>/pseudo_masks` (train the segmentation branch on it)."""
    from envs.build import container_max_height
    from src.data.datasets import iter_scenes

    if service is None:
        from envs.build import build_reward_service

        service = build_reward_service(cfg, cfg.rl.prior_checkpoint)
    root = Path(run_dir) / "pseudo_masks"
    if root.exists():  # an unfinished earlier start: the baseline is redone from its first scene
        print(f"[random_masks] {root} holds an unfinished start: written again from the first scene")
        shutil.rmtree(root)
    b = cfg.rl.buffer
    with PseudoMaskBuffer(root, capacity=int(b.capacity), max_scene_points=int(b.max_scene_points),
                          merge_iou=float(cfg.rl.masks.merge_iou), containment=float(cfg.rl.masks.containment)) as buffer:
        c = cfg.rl.container
        counts = write_random_container_masks(
            service, iter_scenes(cfg.data, "train", int(cfg.seed)), buffer, int(cfg.baselines.random_containers.per_scene),
            int(cfg.policy.n_points), container_max_height(cfg), int(cfg.seed), float(c.init_radius),
            float(c.min_radius), float(cfg.rl.resize_ratio))
    return counts | {"pseudo_masks": str(root)}
