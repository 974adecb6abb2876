"""Build the discovery environment from config: `ContainerEnv` + `PriorReward` + `StepCounter`."""
from __future__ import annotations

from typing import Callable, Sequence

from torchrl.envs import Compose, StepCounter, TransformedEnv

from envs.container_env import ContainerEnv
from envs.prior_reward import PriorReward
from envs.structure import StructurePlanes
from src.data.scene import Scene


def container_max_height(cfg) -> float | None:
    """`rl.container.max_height`, or the dataset's cap when that is null (1.05 synthetic, 1.8 real)."""
    h = cfg.rl.container.max_height
    return cfg.data.container_max_height if h is None else h


def make_env(cfg, scenes: Sequence[Scene | Callable[[], Scene]], service, seed: int | None = None) -> TransformedEnv:
    """The env of `python -m src.train rl`: batch [rl.n_agents], reward from `service`, at most
    `rl.max_steps` steps per episode."""
    rl, c = cfg.rl, cfg.rl.container
    base = ContainerEnv(scenes, n_agents=int(rl.n_agents), n_points=int(cfg.policy.n_points),
                        block_radius=float(rl.block_radius), init_radius=float(c.init_radius),
                        min_radius=float(c.min_radius), max_radius=float(c.max_radius),
                        max_height=container_max_height(cfg), min_points=int(c.min_points),
                        move_step=float(rl.move_step), resize_ratio=float(rl.resize_ratio),
                        seed=int(cfg.seed if seed is None else seed),
                        floor_margin=None if c.floor_margin is None else float(c.floor_margin),
                        structure=StructurePlanes.from_config(c.get("structure")))
    reward = PriorReward(service, positive=float(rl.reward.positive), negative=float(rl.reward.negative),
                         superpoint_vote=bool(rl.reward.superpoint_vote))
    return TransformedEnv(base, Compose(reward, StepCounter(max_steps=int(rl.max_steps))))
