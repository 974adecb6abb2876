"""The reward's scorer from config: the in-process priors service over a trained prior bundle (its
verdict settings from `prior.objectness`, `prior.mesh`, `data.chamfer_threshold` and the `rl.reward`
checks), or, with `prior=oracle`, diagnostics only, the ground-truth oracle. The bundle's networks go to
the config's `device`; the service is handed CPU data."""
from __future__ import annotations

from envs.build import container_max_height
from priors.build import build_verdict_settings, bundle_verdict_settings
from priors.bundle import load_prior_bundle
from priors.oracle import OraclePrior
from priors.service import PriorService
from priors.verdict_cache import VerdictCache
from src.core.device import resolve_device
from src.core.errors import GrabsError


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
