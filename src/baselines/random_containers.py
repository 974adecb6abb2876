"""Ablation (3) "random containers": containers that no trained agent places, judged by the prior;
the positives become pseudo masks for the segmentation branch. `baselines.random_containers.mode`:

  cylinders      (the paper's ablation) `per_scene` cylinders per training scene at random points
                 and lattice radii, each judged once, on the whole scene's points.
  random_policy  (our option) the agents' own environment driven by uniform random actions
                 (the actor of `policy=random`, whatever `policy.kind` says): the same training rooms
                 in the same order, the same containers (structure planes, floor margin) and reward
                 checks, and exactly the agent's verdict budget, `rl.n_agents` x `rl.max_steps`
                 verdicts in each of `rl.iterations` rooms. Its config.yaml is the config as given.
"""
from __future__ import annotations

import shutil
from pathlib import Path

import numpy as np
import torch

from src.baselines.containers import score_cylinders
from src.data.scene import Scene
from src.masks.buffer import PseudoMaskBuffer
from src.core.run_dir import check_config, record_config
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


MODES = ("cylinders", "random_policy")


def verdict_budget(cfg) -> dict:
    """Training rooms and verdicts per room of the agent (`rl`) and of this baseline's mode."""
    agent = {"rooms": int(cfg.rl.iterations), "verdicts_per_room": int(cfg.rl.n_agents) * int(cfg.rl.max_steps)}
    r = cfg.baselines.random_containers
    if str(r.mode) == "random_policy":
        return {"agent": agent, "random_containers": dict(agent)}
    return {"agent": agent, "random_containers": {"rooms": int(cfg.data.scenes.train), "verdicts_per_room": int(r.per_scene)}}


def run_random_containers(cfg, run_dir, service=None) -> dict:
    """`python -m src.train random_masks`: the random containers of `baselines.random_containers.mode`
    -> `<run_dir>/pseudo_masks` (train the segmentation branch on it)."""
    from src.core.config import container_max_height
    from src.core.errors import GrabsError
    from src.data.datasets import iter_scenes

    mode = str(cfg.baselines.random_containers.mode)
    if mode not in MODES:
        raise GrabsError(f"baselines.random_containers.mode must be one of {', '.join(MODES)}, got {mode!r}")
    if mode == "random_policy":   # the config as given (its policy.kind unread), the actor chosen here
        from policies.build import random_actor_critic
        from src.rl.trainer import RLTrainer

        return RLTrainer(cfg, run_dir, service=service, actor_critic=random_actor_critic).train() | {"mode": mode}
    check_config(run_dir, cfg)
    if service is None:
        from src.rl.reward import build_reward_service

        service = build_reward_service(cfg, cfg.rl.prior_checkpoint)
    record_config(run_dir, cfg)                           # the baseline has started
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
            int(cfg.policy.n_points), container_max_height(cfg.rl, cfg.data), int(cfg.seed), float(c.init_radius),
            float(c.min_radius), float(cfg.rl.resize_ratio))
    return counts | {"pseudo_masks": str(root), "mode": mode}
