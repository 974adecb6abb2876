"""The baselines by name, from config — used by `python -m src.evaluate baseline NAME` and the pipeline.

  hdbscan    scikit-learn HDBSCAN on the points
  efem       the EFEM-style search with the frozen prior (rl.prior_checkpoint, or prior=oracle)
  discovery  ablation (4): a trained agent's masks (its `train rl` run directory)
Ablation (3), random containers, writes pseudo masks instead: `python -m src.train random_masks`,
then `python -m src.train seg seg.pseudo_masks=<that run>/pseudo_masks`.
"""
from __future__ import annotations

from pathlib import Path

from src.core.errors import GrabsError

BASELINES = ("hdbscan", "efem", "discovery")


def build_baseline(name: str, cfg, service=None, rl_run: str | Path | None = None):
    """A `predict(scene) -> (masks (K, N), scores (K,))`; `service` defaults to the configured prior's."""
    if name == "hdbscan":
        from src.baselines.hdbscan_baseline import HDBSCANBaseline

        return HDBSCANBaseline(cfg.baselines.hdbscan)
    if name not in BASELINES:
        raise GrabsError(f"unknown baseline '{name}'; available: {', '.join(BASELINES)}")
    if service is None:
        from src.rl.reward import build_reward_service

        service = build_reward_service(cfg, cfg.rl.prior_checkpoint)
    if name == "efem":
        from src.core.config import container_max_height
        from src.baselines.efem_search import EFEMSearch

        c = cfg.rl.container
        return EFEMSearch(service, cfg.baselines.efem, int(cfg.policy.n_points), container_max_height(cfg.rl, cfg.data),
                          float(c.min_radius), float(c.max_radius), float(cfg.rl.masks.merge_iou),
                          float(cfg.rl.masks.containment), int(cfg.seed))
    from src.evaluation.rl import DiscoveryOnly
    from src.rl.checkpoint import load_actor

    actor, encoder = load_actor(cfg, rl_run)        # the agent's weights only: the run's buffer stays closed
    return DiscoveryOnly(cfg, actor, encoder, service, int(cfg.seed))
