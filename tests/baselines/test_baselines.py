import numpy as np
import torch

from priors.oracle import OraclePrior
from src.baselines.containers import merged_masks, score_cylinders
from src.baselines.efem_search import EFEMSearch
from src.baselines.hdbscan_baseline import hdbscan_masks
from src.baselines.random_containers import random_cylinders, write_random_container_masks
from src.data.scene import Scene
from src.masks.buffer import PseudoMaskBuffer
from src.masks.store import PseudoMaskStore
from omegaconf import OmegaConf


def _room(seed=0):
    """A sparse 4 x 4 floor and three dense 0.5-wide boxes (instances 1-3)."""
    rng = np.random.default_rng(seed)
    floor = np.c_[rng.uniform(0, 4, (600, 2)), np.zeros(600)]
    parts, inst = [floor], [np.zeros(600, int)]
    for i, (x, y) in enumerate([(1.0, 1.0), (3.0, 1.0), (2.0, 3.0)], start=1):
        parts.append(np.c_[rng.uniform(x - 0.25, x + 0.25, 500), rng.uniform(y - 0.25, y + 0.25, 500), rng.uniform(0.05, 0.5, 500)])
        inst.append(np.full(500, i))
    instance = np.concatenate(inst)
    return Scene(f"room{seed}", np.concatenate(parts).astype(np.float32), instance, (instance > 0).astype(int))


def _ious(masks, instance):
    return [max(((m & (instance == i)).sum() / (m | (instance == i)).sum()) for i in (1, 2, 3)) for m in masks]


def test_hdbscan_finds_the_dense_boxes():
    scene = _room()
    masks, scores = hdbscan_masks(scene.points, min_cluster_size=100, min_samples=10, max_fraction=0.3)
    assert masks.shape[1] == scene.num_points and len(scores) == len(masks) and ((0 <= scores) & (scores <= 1)).all()
    assert sum(iou >= 0.5 for iou in _ious(masks, scene.instance)) >= 2     # a box touching the floor may merge with it
    assert all(m.sum() <= 0.3 * scene.num_points for m in masks)          # the floor-sized cluster is dropped


def test_score_cylinders_expands_the_candidate_to_the_whole_container():
    scene = _room()
    oracle = OraclePrior(coverage=0.9, purity=0.8)
    states = np.array([[1.0, 1.0, 0.45], [3.0, 3.0, 0.3]], np.float32)     # box 1 whole; empty floor
    out = score_cylinders(oracle, scene, states, 128, torch.Generator().manual_seed(0))
    (idx, score, pos), (_, _, pos2) = out
    assert pos and not pos2 and score > 9
    box = scene.instance[idx] == 1
    assert len(idx) > 128 and box.sum() >= 0.98 * 500 and box.mean() >= 0.97   # the whole box, not the 128 slots
    masks, scores = merged_masks([(idx, score), (idx[:480], score - 1)], scene.num_points)
    assert len(masks) == 1 and scores[0] == np.float32(score)                 # the duplicate merged away


def test_efem_search_refines_seeds_onto_objects():
    scene = _room()
    cfg = OmegaConf.create({"n_seeds": 8, "init_radius": 0.8, "iterations": 3, "margin": 1.2})
    search = EFEMSearch(OraclePrior(coverage=0.9, purity=0.8), cfg, n_points=256, max_height=None, seed=0)
    masks, scores = search(scene)
    assert len(masks) >= 2 and all(iou > 0.9 for iou in _ious(masks, scene.instance))
    again = search(scene)
    assert np.array_equal(again[0], masks) and np.array_equal(again[1], scores)   # seeded


def test_random_containers_write_pseudo_masks(tmp_path):
    scene = _room()
    rng = np.random.default_rng(0)
    cyl = random_cylinders(scene, 200, rng)
    assert cyl.shape == (200, 3) and np.isclose(cyl[:, 2].max(), 1.5) and cyl[:, 2].min() >= 0.15 * 0.75
    with PseudoMaskBuffer(tmp_path / "pm") as buffer:
        counts = write_random_container_masks(OraclePrior(coverage=0.9, purity=0.8), [scene], buffer, 50, 256, None, seed=0)
    store = PseudoMaskStore(tmp_path / "pm")
    assert counts["containers"] == 50 and counts["masks_kept"] == store.count() <= counts["positives"]
    if store.count():
        masks, _ = store.load(scene.scene_id)
        assert all(iou > 0.9 for iou in _ious(masks, scene.instance))


def test_build_baseline_errors():
    import pytest

    from src.baselines.build import build_baseline
    from src.core.config import load_config
    from src.core.errors import GrabsError

    cfg = load_config(["experiment=smoke", "prior=oracle"])
    with pytest.raises(GrabsError, match="unknown baseline 'kmeans'"):
        build_baseline("kmeans", cfg)
    with pytest.raises(GrabsError, match="needs a `train rl` run directory"):
        build_baseline("discovery", cfg, rl_run="/nonexistent")
    assert callable(build_baseline("efem", cfg)) and callable(build_baseline("hdbscan", cfg))


def test_random_policy_mode_acts_randomly_and_records_the_config_as_given(smoke_rooms_cache, tmp_path):
    """mode=random_policy: the agents' env with the parameter-free random actor, chosen in code; the
    run's config.yaml is the config it was given (policy.kind included), nothing trained."""
    from src.baselines.random_containers import run_random_containers
    from src.core.config import load_config
    from src.rl.checkpoint import read_rl_state, rl_checkpoint_path

    cfg = load_config(["experiment=smoke", "prior=oracle", f"data.cache_dir={smoke_rooms_cache}", f"run.root={tmp_path}",
                       "baselines.random_containers.mode=random_policy"])
    summary = run_random_containers(cfg, tmp_path / "r")
    assert summary["mode"] == "random_policy" and summary["iterations"] == 2
    recorded = OmegaConf.load(tmp_path / "r" / "config.yaml")
    assert recorded.policy.kind == cfg.policy.kind == "transformer"
    assert read_rl_state(rl_checkpoint_path(tmp_path / "r"))["actor"] == {}      # no weights: uniform actions
    header = (tmp_path / "r" / "rl.csv").read_text().splitlines()[0].split(",")
    assert "loss_objective" not in header                                          # no PPO update
