"""What the RL loop reads out of one rollout [A, T]: episode statistics, the positive candidate
masks (as scene point indices), the failed-trajectory drop, and the ground-truth diagnostic.

A rollout and its scene are all the read-out needs: the rollout names its scene (`visit`,
`scene_index`, which `policies.scene_policy.SceneFeed` turns into the `Scene`) and carries what
makes its blocks ("blocks", envs/blocks.py), wherever the env that made it ran.

The diagnostic (`mask_matches_gt`) is only logged: nothing in training or selection reads it.
Devices: the env and so the rollout stay on the CPU; `rollout_scene` runs the actor's networks on
their device (`policies.DevicePolicy`).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch
from tensordict import TensorDictBase

from envs.blocks import read_blocks
from envs.container_geometry import expand_mask
from policies.build import DevicePolicy
from policies.scene_policy import SceneFeed, ScenePolicy
from src.core.device import module_device, to_numpy


@dataclass
class RolloutStats:
    mean_reward: float
    episodes: int          # episodes that ended (positive verdict or step limit) in the rollout
    successes: int         # episodes that ended on a positive verdict
    mean_episode_length: float

    @property
    def success_rate(self) -> float:
        return self.successes / max(self.episodes, 1)


@torch.no_grad()
def rollout_scene(env, actor, feed: SceneFeed | None, max_steps: int, device: torch.device | None = None,
                  amp: str = "off") -> TensorDictBase:
    """Reset `env` to its next scene and roll `actor` out for `max_steps` steps (agents that end
    early restart in place) -> the [A, T] rollout, on the CPU with the env. `feed` (over the env's
    scenes) shows the actor's encoder the scene. The actor's networks run on `device` (default:
    where its parameters are) under `autocast(device, amp)`; its actions are drawn on the CPU, from
    the global RNG, and handed to the env there."""
    policy = ScenePolicy(DevicePolicy(actor, module_device(actor) if device is None else device, amp), feed)
    td = env.reset()
    return env.rollout(int(max_steps), policy=policy, tensordict=td, auto_reset=False, break_when_any_done=False)


def positive_flags(rollout: TensorDictBase) -> torch.Tensor:
    """(A, T) bool: the transitions whose new container got a positive verdict."""
    return rollout["next", "candidate_score"].squeeze(-1) > 0


def rollout_stats(rollout: TensorDictBase) -> RolloutStats:
    done = rollout["next", "done"].squeeze(-1)
    steps = rollout["next", "step_count"].squeeze(-1).float()
    positive = positive_flags(rollout)
    return RolloutStats(mean_reward=float(rollout["next", "reward"].mean()), episodes=int(done.sum()),
                        successes=int(positive.sum()),
                        mean_episode_length=float(steps[done].mean()) if done.any() else float("nan"))


def positive_masks(rollout: TensorDictBase, scene) -> list[tuple[np.ndarray, float]]:
    """Every positive candidate of the rollout [A, T] as (scene point indices (M,), score), in
    (agent, time) order; `scene` is the rollout's. The mask over the K sampled slots is expanded
    to all the container's points in the agent's block."""
    out = []
    flags = positive_flags(rollout)
    if not flags.any():
        return out
    nxt = rollout["next"]
    xyz = scene.points
    blocks = read_blocks(rollout["blocks"][:, 0], xyz)
    for a, t in torch.nonzero(flags).tolist():
        valid = to_numpy(nxt["valid"][a, t])
        slots = to_numpy(nxt["point_index"][a, t])[valid]
        cand = to_numpy(nxt["candidate"][a, t])[valid]
        block = to_numpy(blocks.index[a][blocks.valid[a]])
        indices = expand_mask(xyz, block, to_numpy(nxt["state"][a, t]), blocks.floor, blocks.max_height, slots, cand)
        if len(indices):
            out.append((indices, float(nxt["candidate_score"][a, t])))
    return out


def episode_ids(done: torch.Tensor) -> torch.Tensor:
    """(A, T) done -> (A, T) episode number per agent (an episode includes its done step)."""
    d = done.long()
    return torch.cumsum(d, dim=1) - d


def keep_transitions(rollout: TensorDictBase, drop_fraction: float, rng: np.random.Generator,
                     min_failed: int) -> torch.Tensor:
    """(A, T) bool: all transitions, minus `drop_fraction` of the failed trajectories (no positive
    verdict) when more than `min_failed` of them exist (the authors' option; 0 keeps everything)."""
    a, t = rollout.batch_size
    done = rollout["next", "done"].squeeze(-1)
    keep = torch.ones(a, t, dtype=torch.bool, device=done.device)
    if drop_fraction <= 0:
        return keep
    ep = episode_ids(done)
    success = positive_flags(rollout)
    failed = [(i, e) for i in range(a) for e in torch.unique(ep[i]).tolist() if not success[i][ep[i] == e].any()]
    if len(failed) <= min_failed:
        return keep
    drop = rng.choice(len(failed), size=int(round(drop_fraction * len(failed))), replace=False)
    for j in drop:
        i, e = failed[j]
        keep[i] &= ep[i] != e
    return keep


def mask_matches_gt(indices: np.ndarray, instance: np.ndarray, iou: float = 0.5) -> bool:
    """Diagnostic only: does the mask overlap one ground-truth instance (id > 0) with IoU >= iou?"""
    if len(indices) == 0:
        return False
    labels = instance[indices]
    ids, inter = np.unique(labels[labels > 0], return_counts=True)
    if len(ids) == 0:
        return False
    sizes = np.bincount(instance, minlength=int(ids.max()) + 1)[ids]
    return bool((inter / (len(indices) + sizes - inter) >= iou).any())
