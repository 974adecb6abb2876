"""Measuring a discovery agent: success rate of its episodes and the precision of its masks, and
the agent alone as a segmentation method (ablation (4), "discovery branch only").

Precision here is a diagnostic against ground truth (a mask counts when it overlaps one GT
instance with IoU >= 0.5); it is reported, never used to train or select anything.
"""
from __future__ import annotations

import numpy as np
import torch

from envs.build import make_env
from policies.scene_policy import SceneFeed
from src.baselines.containers import merged_masks
from src.core.device import precision
from src.data.datasets import SceneSequence
from src.data.scene import Scene
from src.masks.store import PseudoMaskStore
from src.rl.rollout import RolloutStats, mask_matches_gt, positive_masks, rollout_scene, rollout_stats


def store_precision(store: PseudoMaskStore, instances: dict[str, np.ndarray],
                    background_fraction: float = 0.95) -> tuple[int, int, int]:
    """(masks, masks matching a GT instance, masks of background only: at least `background_fraction`
    of their points unlabelled) over the store's scenes found in `instances` (id -> (N,)); a
    diagnostic, never used for training."""
    total = matched = background = 0
    for scene_id in store.scene_ids():
        if scene_id not in instances:
            continue
        masks, _ = store.load(scene_id)
        total += len(masks)
        matched += sum(mask_matches_gt(np.flatnonzero(m), instances[scene_id]) for m in masks)
        background += sum(float(np.mean(instances[scene_id][m] == 0)) >= background_fraction for m in masks)
    return total, matched, background


@torch.no_grad()
def discover(env, feed: SceneFeed, actor, cfg) -> tuple[RolloutStats, Scene, np.ndarray, np.ndarray]:
    """Reset `env` to its next scene, roll out `rl.max_steps` steps (actions sampled, as in
    training; the actor's networks run where its parameters are, under the config's `amp`; `feed`
    shows them the scene) -> (stats, the scene, merged masks (K, N) bool, scores (K,))."""
    rollout = rollout_scene(env, actor, feed, int(cfg.rl.max_steps), amp=precision(cfg.amp))
    scene = feed.show(rollout)
    masks, scores = merged_masks(positive_masks(rollout, scene), scene.num_points,
                                 float(cfg.rl.masks.merge_iou), float(cfg.rl.masks.containment),
                                 int(cfg.rl.masks.min_hits))
    return rollout_stats(rollout), scene, masks, scores


def _env_for(cfg, scenes, service, encoder, seed):
    """The env over `scenes` and the feed that shows `encoder` its scenes (a fresh pair: visits count from 0)."""
    scenes = SceneSequence(scenes)
    return make_env(cfg, scenes, service, seed=seed), SceneFeed(scenes, encoder)


def evaluate_policy(cfg, actor, encoder, service, scenes: list, seed: int = 0) -> dict:
    """One rollout per scene: success rate of the ended episodes, mean reward, and the precision of
    the positive masks after merging them per scene (what a buffer would hold)."""
    env, feed = _env_for(cfg, scenes, service, encoder, seed)
    episodes = successes = kept = matched = 0
    rewards = []
    for _ in range(len(scenes)):
        stats, scene, masks, _ = discover(env, feed, actor, cfg)
        episodes, successes = episodes + stats.episodes, successes + stats.successes
        rewards.append(stats.mean_reward)
        kept += len(masks)
        matched += sum(mask_matches_gt(np.flatnonzero(m), scene.instance) for m in masks)
    return {"scenes": len(scenes), "episodes": episodes, "successes": successes,
            "success_rate": successes / max(episodes, 1), "mean_reward": float(np.mean(rewards)),
            "masks": kept, "masks_matching_gt": matched, "mask_precision": matched / kept if kept else 0.0}


class DiscoveryOnly:
    """Ablation (4): the trained agent's merged positive masks on a scene are the prediction."""

    def __init__(self, cfg, actor, encoder, service, seed: int = 0):
        self.cfg, self.actor, self.encoder, self.service, self.seed = cfg, actor, encoder, service, int(seed)

    def __call__(self, scene) -> tuple[np.ndarray, np.ndarray]:
        env, feed = _env_for(self.cfg, [scene], self.service, self.encoder, self.seed)
        _, _, masks, scores = discover(env, feed, self.actor, self.cfg)
        return masks, scores
