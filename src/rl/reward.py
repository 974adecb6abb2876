"""The reward's scorer from config: the in-process priors service over a trained prior bundle (its
verdict settings, every check included, from `VerdictSettings.from_config`), or, with `prior=oracle`,
diagnostics only, the ground-truth oracle. The bundle's networks go to the config's `device`; the
service is handed CPU data."""
from __future__ import annotations

from priors.bundle import load_prior_bundle
from priors.oracle import OraclePrior
from priors.service import PriorService
from priors.verdict_cache import VerdictCache
from priors.verdict_settings import VerdictSettings
from src.core.device import resolve_device
from src.core.errors import GrabsError


def build_reward_service(cfg, prior_checkpoint=None, log=print):
    """cfg: the full config; prior_checkpoint: a prior bundle or its run directory (not for the oracle).

    The verdict follows the config (`prior.objectness`, `prior.mesh`, `data.chamfer_threshold`, the
    `rl.reward` checks); where the prior's own settings differ from those the bundle was evaluated
    with, one line says so. The latent reference (`prior.objectness.latent_check`) is fitted with the
    prior: the bundle's is used. The bundle's networks are loaded onto `cfg.device`; the service is
    handed CPU data."""
    if cfg.prior.kind == "oracle":
        return OraclePrior(coverage=float(cfg.prior.oracle.coverage), purity=float(cfg.prior.oracle.purity),
                           min_points=int(cfg.prior.objectness.min_candidate_points))
    if prior_checkpoint is None:
        raise GrabsError("the reward needs a trained prior: pass its bundle (runs/<prior run>/checkpoints/prior.pt)")
    settings = VerdictSettings.from_config(cfg.prior, cfg.data, cfg.rl)
    bundle = load_prior_bundle(prior_checkpoint, device=resolve_device(cfg.device))
    changed = settings.without_reward_checks().differences(VerdictSettings.from_bundle(bundle))
    if changed:
        log(f"[reward] verdict settings from the config, not the prior bundle's: {'; '.join(changed)}")
    if bool(cfg.prior.objectness.latent_check.enabled) != (bundle.get("latent_reference") is not None):
        log(f"[reward] prior.objectness.latent_check is fitted with the prior: the bundle's "
            f"({'on' if bundle.get('latent_reference') is not None else 'off'}) is used")
    s = cfg.prior.service
    cache = VerdictCache(max_entries=int(s.cache_entries)) if int(s.cache_entries) > 0 else None
    return PriorService.from_bundle(bundle, settings, s, cache=cache)
