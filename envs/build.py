"""Build the discovery environment from config: `ContainerEnv` + `PriorReward` + `StepCounter`, and
the scorer behind the reward (the in-process priors service over a trained prior bundle, or, with
`prior=oracle`, diagnostics only, the ground-truth oracle). The env stays on the CPU; the prior
bundle's networks go to the config's `device`."""
from __future__ import annotations

from typing import Callable, Sequence

from torchrl.envs import Compose, StepCounter, TransformedEnv

from envs.container_env import ContainerEnv, VisitPlan
from envs.prior_reward import PriorReward
from envs.structure import StructurePlanes
from priors.build import build_verdict_settings, bundle_verdict_settings
from priors.evaluation import load_prior_bundle
from priors.oracle import OraclePrior
from priors.service import PriorService
from priors.verdict_cache import VerdictCache
from src.core.device import resolve_device
from src.data.scene import Scene
from src.core.errors import GrabsError


def container_max_height(cfg) -> float | None:
    """`rl.container.max_height`, or the dataset's cap when that is null (1.05 synthetic, 1.8 real)."""
    h = cfg.rl.container.max_height
    return cfg.data.container_max_height if h is None else h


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
                        max_height=container_max_height(cfg), min_points=int(c.min_points),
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
    reward = PriorReward(service, positive=float(rl.reward.positive), negative=float(rl.reward.negative),
                         superpoint_vote=bool(rl.reward.superpoint_vote))
    return TransformedEnv(base, Compose(reward, StepCounter(max_steps=int(rl.max_steps))))


def split_check(split) -> dict:
    """`rl.reward.split` -> the service's split_share / split_gap (our option; share null = off)."""
    if split.share is None:
        return {}
    share, gap = float(split.share), float(split.gap)
    if not (0.0 < share <= 0.5 and gap > 1.0):
        raise GrabsError(f"rl.reward.split needs share in (0, 0.5] and gap > 1 (median spacings), got {share}, {gap}")
    return {"split_share": share, "split_gap": gap}


def side_check(side) -> dict:
    """`rl.reward.side` -> the service's side_margin / side_share (our option; margin null = off)."""
    if side.margin is None:
        return {}
    margin, share = float(side.margin), float(side.share)
    if not (margin > 0.0 and 0.0 < share < 1.0):
        raise GrabsError(f"rl.reward.side needs margin > 0 (m) and share in (0, 1), got {margin}, {share}")
    return {"side_margin": margin, "side_share": share}


def build_reward_service(cfg, prior_checkpoint=None, log=print):
    """cfg: the full config; prior_checkpoint: a prior bundle or its run directory (not for the oracle).

    The verdict follows the config (`prior.objectness`, `prior.mesh`, `data.chamfer_threshold`);
    where it differs from the settings the bundle was evaluated with, one line says so. The latent
    reference (`prior.objectness.latent_check`) is fitted with the prior: the bundle's is used.
    The bundle's networks are loaded onto `cfg.device`; the service is handed CPU data."""
    if cfg.prior.kind == "oracle":
        return OraclePrior(coverage=float(cfg.prior.oracle.coverage), purity=float(cfg.prior.oracle.purity),
                           min_points=int(cfg.prior.objectness.min_candidate_points))
    if prior_checkpoint is None:
        raise GrabsError("the reward needs a trained prior: pass its bundle (runs/<prior run>/checkpoints/prior.pt)")
    bundle = load_prior_bundle(prior_checkpoint, device=resolve_device(cfg.device))
    settings = build_verdict_settings(cfg.prior, float(cfg.data.chamfer_threshold))
    changed = settings.differences(bundle_verdict_settings(bundle))
    if changed:
        log(f"[reward] verdict settings from the config, not the prior bundle's: {'; '.join(changed)}")
    if bool(cfg.prior.objectness.latent_check.enabled) != (bundle.get("latent_reference") is not None):
        log(f"[reward] prior.objectness.latent_check is fitted with the prior: the bundle's "
            f"({'on' if bundle.get('latent_reference') is not None else 'off'}) is used")
    s = cfg.prior.service
    cache = VerdictCache(max_entries=int(s.cache_entries)) if int(s.cache_entries) > 0 else None
    bounds = cfg.data.object_size_bounds if bool(cfg.rl.reward.size_checks) else None   # null or off: no checks
    margin, cap = cfg.rl.reward.cap_margin, container_max_height(cfg)
    if margin is not None and cap is None:
        raise GrabsError("rl.reward.cap_margin needs a container height cap (rl.container.max_height or "
                         "data.container_max_height), and both are null")
    return PriorService.from_bundle(bundle, settings, s, cache=cache,
                                    size_bounds=None if bounds is None else dict(bounds),
                                    cut_height=None if margin is None else float(cap) - float(margin),
                                    min_height=None if cfg.rl.reward.min_height is None else float(cfg.rl.reward.min_height),
                                    **split_check(cfg.rl.reward.split), **side_check(cfg.rl.reward.side))
