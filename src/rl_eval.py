"""Measuring a discovery agent: success rate of its episodes and the precision of its masks.

Precision here is a diagnostic against ground truth (a mask counts when it overlaps one GT
instance with IoU >= 0.5); it is reported, never used to train or select anything.
"""
from __future__ import annotations

import numpy as np
import torch

from envs.build import make_env
from src.pseudo_masks import PseudoMaskStore, merge_mask
from src.rl_rollout import mask_matches_gt, positive_masks, rollout_stats


def store_precision(store: PseudoMaskStore, instances: dict[str, np.ndarray]) -> tuple[int, int]:
    """(masks, masks matching a GT instance) over the store's scenes found in `instances` (id -> (N,))."""
    total = matched = 0
    for scene_id in store.scene_ids():
        if scene_id not in instances:
            continue
        masks, _ = store.load(scene_id)
        total += len(masks)
        matched += sum(mask_matches_gt(np.flatnonzero(m), instances[scene_id]) for m in masks)
    return total, matched


@torch.no_grad()
def evaluate_policy(cfg, actor, encoder, service, scenes: list, seed: int = 0) -> dict:
    """One rollout of `rl.max_steps` steps per scene (actions sampled, as in training).

    Returns the success rate of the ended episodes, the mean reward, and the precision of the
    positive masks after merging them per scene (what a buffer would hold)."""
    env = make_env(cfg, scenes, service, seed=seed)
    env.base_env.add_scene_listener(lambda s: encoder.set_scene(torch.from_numpy(s.points)))
    episodes = successes = 0
    rewards, kept, matched = [], 0, 0
    for _ in range(len(scenes)):
        td = env.reset()
        rollout = env.rollout(int(cfg.rl.max_steps), policy=actor, tensordict=td, auto_reset=False,
                              break_when_any_done=False)
        stats = rollout_stats(rollout)
        episodes, successes = episodes + stats.episodes, successes + stats.successes
        rewards.append(stats.mean_reward)
        scene = env.base_env.scene
        masks, scores = np.zeros((0, scene.num_points), bool), np.zeros(0, np.float32)
        for indices, score in positive_masks(rollout, env.base_env):
            m = np.zeros(scene.num_points, bool)
            m[indices] = True
            masks, scores, _ = merge_mask(masks, scores, m, score, float(cfg.rl.masks.merge_iou),
                                          float(cfg.rl.masks.containment))
        kept += len(masks)
        matched += sum(mask_matches_gt(np.flatnonzero(m), scene.instance) for m in masks)
    return {"scenes": len(scenes), "episodes": episodes, "successes": successes,
            "success_rate": successes / max(episodes, 1), "mean_reward": float(np.mean(rewards)),
            "masks": kept, "masks_matching_gt": matched, "mask_precision": matched / kept if kept else 0.0}
