"""Build the discovery environment from config: `ContainerEnv` + `PriorReward` + `StepCounter`, around a
scorer built elsewhere (src/rl/reward.py wires the prior into one). The env stays on the CPU."""
from __future__ import annotations

from typing import Callable, Sequence

from torchrl.envs import Compose, StepCounter, TransformedEnv

from envs.container_env import ContainerEnv, VisitPlan
from envs.prior_reward import PriorReward
from envs.structure import StructurePlanes
from src.core.config import container_max_height
from src.data.scene import Scene


def build_structure_planes(cfg) -> StructurePlanes | None:
    """`rl.container.structure` -> planes, or None when its `distance` is null (the option is off)."""
    if cfg is None or cfg.get("distance") is None:
        return None
    return StructurePlanes(distance=float(cfg.distance), min_fraction=float(cfg.min_fraction),
                           min_extent=float(cfg.min_extent), max_planes=int(cfg.max_planes))


def make_container_env(cfg, scenes: Sequence[Scene | Callable[[], Scene]], seed: int | None = None,
                       visits: VisitPlan | None = None) -> ContainerEnv:
    """The base env alone (no reward): batch [rl.n_agents], the config's containers and blocks."""
    rl, c = cfg.rl, cfg.rl.container
    return ContainerEnv(scenes, n_agents=int(rl.n_agents), n_points=int(cfg.policy.n_points),
                        block_radius=float(rl.block_radius), init_radius=float(c.init_radius),
                        min_radius=float(c.min_radius), max_radius=float(c.max_radius),
                        max_height=container_max_height(rl, cfg.data), min_points=int(c.min_points),
                        move_step=float(rl.move_step), resize_ratio=float(rl.resize_ratio),
                        seed=int(cfg.seed if seed is None else seed),
                        floor_margin=None if c.floor_margin is None else float(c.floor_margin),
                        structure=build_structure_planes(c.get("structure")), visits=visits)


def make_env(cfg, scenes: Sequence[Scene | Callable[[], Scene]], service, seed: int | None = None,
             visits: VisitPlan | None = None) -> TransformedEnv:
    """The env of `python -m src.train rl`: batch [rl.n_agents], reward from `service`, at most
    `rl.max_steps` steps per episode; `visits` as `ContainerEnv`'s (None: every visit in turn)."""
    rl = cfg.rl
    base = make_container_env(cfg, scenes, seed, visits)
    reward = PriorReward(service, positive=float(rl.reward.positive), negative=float(rl.reward.negative))
    return TransformedEnv(base, Compose(reward, StepCounter(max_steps=int(rl.max_steps))))
