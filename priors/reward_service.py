"""Build the scorer behind the reward from config: the in-process priors service over a trained
prior bundle, or (`prior=oracle`, diagnostics only) the ground-truth oracle."""
from __future__ import annotations

from envs.build import container_max_height
from priors.evaluation import load_prior_bundle
from priors.oracle import OraclePrior
from priors.service import PriorService
from priors.verdict_cache import VerdictCache
from src.errors import GrabsError


def build_reward_service(cfg, prior_checkpoint=None):
    """cfg: the full config; prior_checkpoint: a prior bundle or its run directory (not for the oracle)."""
    if cfg.prior.kind == "oracle":
        return OraclePrior(coverage=float(cfg.prior.oracle.coverage), purity=float(cfg.prior.oracle.purity),
                           min_points=int(cfg.prior.objectness.min_candidate_points))
    if prior_checkpoint is None:
        raise GrabsError("the reward needs a trained prior: pass its bundle (runs/<prior run>/checkpoints/prior.pt)")
    bundle = load_prior_bundle(prior_checkpoint)
    s = cfg.prior.service
    cache = VerdictCache(max_entries=int(s.cache_entries)) if int(s.cache_entries) > 0 else None
    bounds = cfg.data.object_size_bounds if bool(cfg.rl.reward.size_checks) else None   # null or off: no checks
    margin, cap = cfg.rl.reward.cap_margin, container_max_height(cfg)
    if margin is not None and cap is None:
        raise GrabsError("rl.reward.cap_margin needs a container height cap (rl.container.max_height or "
                         "data.container_max_height), and both are null")
    return PriorService.from_bundle(bundle, float(cfg.data.chamfer_threshold), s, cache=cache,
                                    size_bounds=None if bounds is None else dict(bounds),
                                    cut_height=None if margin is None else float(cap) - float(margin),
                                    min_height=None if cfg.rl.reward.min_height is None else float(cfg.rl.reward.min_height))
