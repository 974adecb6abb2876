"""Priors service mechanics with an analytic prior (a sphere whose radius is the points' mean
distance from their centre): every step of the real pipeline runs, with known answers."""
from dataclasses import fields, replace

import numpy as np
import pytest
import torch
from omegaconf import OmegaConf
from torch import nn

from priors.oracle import OraclePrior
from priors.service import PriorService, superpoint_vote
from priors.verdict_cache import VerdictCache
from priors.verdict_settings import CHECKS_OFF, VerdictSettings


class UprightOrientation(nn.Module):
    def forward(self, points, valid=None):
        return torch.zeros(points.shape[0], 3)


class SpherePrior(nn.Module):
    def latent(self, points, valid=None, sample=False):
        w = torch.ones(points.shape[:2]) if valid is None else valid.float()
        return ((points.norm(dim=-1) * w).sum(1) / w.sum(1).clamp_min(1)).unsqueeze(-1)  # (B, 1)

    def sdf(self, z, queries):
        return queries.norm(dim=-1) - z  # (B, Q)


# the prior's own verdict at the analytic prior's scale, every reward check off
SETTINGS = VerdictSettings(sdf_threshold=0.02, chamfer_threshold=0.05, reweight_rounds=True, min_candidate_points=50,
                           grid_resolution=24, grid_extent=0.6, n_surface_samples=2048, ddim_steps=20, input_scale=1.0,
                           **CHECKS_OFF)


def _service(**kw):
    """The service on the analytic prior: verdict settings in `kw` replace those of SETTINGS, the rest
    are the constructor's engine options."""
    names = {f.name for f in fields(VerdictSettings)}
    engine = {k: v for k, v in kw.items() if k not in names}
    settings = replace(SETTINGS, **{k: v for k, v in kw.items() if k in names})
    return PriorService(UprightOrientation(), SpherePrior(), settings, **engine)


def _sphere(rng, n, r=0.35, centre=(2.0, 1.0, 0.5)):
    d = rng.normal(size=(n, 3))
    return (r * d / np.linalg.norm(d, axis=1, keepdims=True) + centre).astype(np.float32)


def _plane(rng, n):
    return np.stack([rng.uniform(0, 1.2, n), rng.uniform(0, 1.2, n), np.zeros(n)], 1).astype(np.float32)


def _batch(clouds, k=400):
    pts, valid = np.zeros((len(clouds), k, 3), np.float32), np.zeros((len(clouds), k), bool)
    for i, c in enumerate(clouds):
        pts[i, :len(c)], valid[i, :len(c)] = c[:k], True
    return pts, valid


@pytest.fixture
def containers():
    rng = np.random.default_rng(0)
    return _batch([_sphere(rng, 400), _plane(rng, 400), _sphere(rng, 300, r=0.25), _plane(rng, 380)])


def test_object_positive_plane_negative(containers):
    s = _service().score(*containers)
    assert s.positive.tolist() == [True, False, True, False]
    assert np.all(s.chamfer[[0, 2]] < 0.05) and np.allclose(s.score[[0, 2]], 10 - s.chamfer[[0, 2]])
    assert s.mask[0].sum() > 200 and not s.mask[2, 300:].any()  # candidate is on the sphere, never padding


def test_batched_equals_per_container_and_dense(containers):
    svc = _service()
    batched = svc.score(*containers)
    dense = _service(coarse_to_fine=False).score(*containers)
    for i in range(4):
        one = svc.score(containers[0][i:i + 1], containers[1][i:i + 1])
        for a, b in zip(one.row(0), batched.row(i)):
            np.testing.assert_array_equal(a, b)  # NaN (typicality not measured) equals NaN
        assert batched.positive[i] == dense.positive[i] and np.isclose(batched.chamfer[i], dense.chamfer[i], atol=1e-5)


def test_cache_hits_equal_fresh_results(containers):
    cache = VerdictCache(max_entries=100)
    svc = _service(cache=cache)
    states = np.array([[0.1 + 0.3, 0.5, 1.5], [1.0, 1.0, 1.0], [2.0, 0.0, 0.75], [0.0, 0.0, 0.5]])
    first = svc.score(*containers, scene_id="room", states=states)
    again_states = states.copy()
    again_states[0, 0] = 0.1 + 0.3 + 0.3 - 0.3  # the same lattice state reached another way
    recon = svc.reconstructions
    second = svc.score(*containers, scene_id="room", states=again_states)
    assert svc.reconstructions == recon and cache.stats()["hits"] == 4
    for i in range(4):
        for a, b in zip(first.row(i), second.row(i)):
            np.testing.assert_array_equal(a, b)  # NaN (typicality not measured) equals NaN


def test_empty_tiny_and_nan_containers_are_negative():
    rng = np.random.default_rng(1)
    nan = _sphere(rng, 400)
    nan[7] = np.nan
    pts, valid = _batch([_sphere(rng, 400), np.zeros((0, 3), np.float32), _sphere(rng, 30), nan])
    s = _service().score(pts, valid)
    assert s.positive.tolist() == [True, False, False, False] and np.isinf(s.chamfer[1:]).all()
    assert not s.mask[1:].any()
    with pytest.raises(ValueError, match=r"\(B, K, 3\)"):
        _service().score(pts[0], valid[0])


def test_size_checks_and_superpoint_vote(containers):
    s = _service(size_bounds=(0.15, 0.6, 1.8)).score(*containers)
    assert not s.positive[0] and s.positive[2]  # the 0.7-wide sphere is too large, the 0.5-wide one passes
    mask = np.array([1, 1, 0, 0, 1, 0], bool)
    sp = np.array([0, 0, 0, 1, 1, 2])
    assert superpoint_vote(mask, np.ones(6, bool), sp).tolist() == [True, True, True, False, False, False]
    pts, valid = containers
    sp = np.broadcast_to(np.arange(pts.shape[1]) // 50, valid.shape)          # superpoints of 50 points
    plain = _service().score(pts, valid)
    voted = _service(superpoint_vote=True).score(pts, valid, superpoints=sp)
    for i in range(len(pts)):                                              # the vote on the plain candidate
        np.testing.assert_array_equal(voted.mask[i], superpoint_vote(plain.mask[i], valid[i], sp[i]))
    unvoted = _service(superpoint_vote=False).score(pts, valid, superpoints=sp)   # the setting off: ignored
    for a, b in zip(unvoted.row(0), plain.row(0)):
        np.testing.assert_array_equal(a, b)


def test_verdict_settings_hold_every_check_and_the_prior_alone_has_none():
    """`VerdictSettings.from_config`: the reward's checks from `rl` (and the data's size bounds and
    container cap); without `rl` (the prior judged alone) they are off."""
    from src.core.config import load_config
    from priors.verdict_settings import OUR_REWARD_CHECKS, REWARD_CHECKS

    cfg = load_config(["experiment=smoke", "data=scans", "rl.reward.cap_margin=0.03", "rl.reward.min_height=0.05",
                       "rl.reward.split.share=0.2", "rl.reward.side.margin=0.04"])
    reward = VerdictSettings.from_config(cfg.prior, cfg.data, cfg.rl)
    assert reward.superpoint_vote and reward.size_bounds == (0.15, 2.0, 1.8) and reward.cut_height == pytest.approx(1.77)
    assert (reward.min_height, reward.split_share, reward.split_gap, reward.side_margin, reward.side_share) == (
        0.05, 0.2, 3.0, 0.04, 0.05)
    alone = VerdictSettings.from_config(cfg.prior, cfg.data)
    assert alone == reward.without_reward_checks() and {getattr(alone, k) for k in REWARD_CHECKS} == {False, None}
    assert "rl.reward.cap_margin: None -> 1.77" in reward.differences(alone)
    sizes_off = load_config(["experiment=smoke", "data=scans", "rl.reward.size_checks=false"])
    assert VerdictSettings.from_config(sizes_off.prior, sizes_off.data, sizes_off.rl).size_bounds is None
    # the switches of our checks, off in the paper's config (the paper-reward row sets them so)
    assert list(OUR_REWARD_CHECKS) == ["rl.reward.cap_margin", "rl.reward.min_height", "rl.reward.split.share",
                                       "rl.reward.side.margin"]
    paper = load_config(["experiment=paper"])
    assert all(OmegaConf.select(paper, k) is None for k in OUR_REWARD_CHECKS)


def test_oracle_prior():
    inst = np.zeros(1000, int)
    inst[:200], inst[200:400] = 1, 2
    oracle = OraclePrior(coverage=0.9)
    oracle.register("room", inst)
    idx = np.stack([np.r_[np.arange(0, 195), np.arange(600, 800)], np.r_[np.arange(200, 300), np.arange(600, 895)]])
    pts = np.zeros((2, 395, 3), np.float32)
    s = oracle.score(pts, np.ones((2, 395), bool), scene_id="room", point_index=idx)
    assert s.positive.tolist() == [True, False]  # 195/200 of object 1 inside; only half of object 2
    assert s.mask[0].sum() == 195 and s.mask[1].sum() == 100 and np.isclose(s.chamfer[1], 0.5)
    with pytest.raises(ValueError, match="registered scene_id"):
        oracle.score(pts, np.ones((2, 395), bool), scene_id="other", point_index=idx)
    two = np.r_[np.arange(0, 200), np.arange(200, 390)][None]   # objects 1 and 2 together
    pure = OraclePrior(coverage=0.9, purity=0.8)
    pure.register("room", inst)
    assert not pure.score(np.zeros((1, 390, 3)), np.ones((1, 390), bool), "room", point_index=two).positive[0]


def test_oracle_measures_coverage_on_the_scene_for_sampled_containers():
    """Given the scene points and the cylinders, a container shown only a sample of its points is
    still judged by the whole instance: object 1 lies in the unit disk at the origin."""
    rng = np.random.default_rng(0)
    points = np.zeros((1000, 3), np.float32)
    points[:200, :2] = rng.uniform(-0.5, 0.5, (200, 2))
    points[200:, :2] = rng.uniform(2.0, 3.0, (800, 2))
    inst = np.r_[np.ones(200, int), np.zeros(800, int)]
    oracle = OraclePrior(coverage=0.9)
    oracle.register("room", inst, points)
    idx = np.arange(0, 200, 2)[None]                       # half of object 1's points are shown
    states = np.array([[0.0, 0.0, 1.0]], np.float32)
    assert oracle.score(points[idx], np.ones((1, 100), bool), "room", states, point_index=idx).positive[0]
    states = np.array([[0.5, 0.0, 0.5]], np.float32)       # the cylinder misses part of the object
    assert not oracle.score(points[idx], np.ones((1, 100), bool), "room", states, point_index=idx).positive[0]


def test_reward_service_from_config(tmp_path):
    from src.rl.reward import build_reward_service
    from src.core.config import load_config
    from src.core.errors import GrabsError

    assert isinstance(build_reward_service(load_config(["prior=oracle", "experiment=smoke"])), OraclePrior)
    with pytest.raises(GrabsError, match="needs a trained prior"):
        build_reward_service(load_config(["experiment=smoke"]))
    with pytest.raises(GrabsError, match="checkpoint not found"):
        build_reward_service(load_config(["experiment=smoke"]), tmp_path / "none.pt")


def test_reward_verdict_follows_the_config_and_says_where_it_differs_from_the_bundle():
    from pathlib import Path

    from src.rl.reward import build_reward_service
    from src.core.config import load_config

    fixture = Path(__file__).resolve().parents[1] / "fixtures" / "quick_prior.pt"
    lines: list[str] = []
    base = ["experiment=quick", "prior.objectness.latent_check.enabled=true",   # as the fixture was trained
            "prior.mesh.grid_resolution=32", "prior.mesh.grid_extent=1.0"]
    same = build_reward_service(load_config(base), fixture, log=lines.append)
    assert lines == [] and same.settings.grid_resolution == 32 and same.settings.sdf_threshold == pytest.approx(0.02)
    changed = build_reward_service(load_config(base + ["prior.mesh.grid_resolution=40", "prior.objectness.sdf_threshold=0.03"]),
                                   fixture, log=lines.append)
    assert changed.settings.grid_resolution == 40 and changed.settings.sdf_threshold == pytest.approx(0.03)
    assert len(lines) == 1 and "prior.mesh.grid_resolution: 32 -> 40" in lines[0]
    assert "prior.objectness.sdf_threshold: 0.02 -> 0.03" in lines[0]
    off = build_reward_service(load_config(base[:1] + base[2:]), fixture, log=lines.append)
    assert off.latent_reference is not None and "the bundle's (on) is used" in lines[-1]


def test_cap_check_rejects_candidates_cut_by_the_container_top():
    rng = np.random.default_rng(3)
    pts, valid = _batch([_sphere(rng, 400, centre=(0.0, 0.0, 0.5))])   # top at 0.85 above the floor
    assert _service(cut_height=0.9).score(pts, valid).positive[0]
    cut = _service(cut_height=0.8)
    s = cut.score(pts, valid)
    assert not s.positive[0] and s.mask[0].any() and cut.reconstructions == 0  # negative before marching cubes


def test_flatness_check_rejects_floor_patches():
    rng = np.random.default_rng(4)
    pts, valid = _batch([_sphere(rng, 400, centre=(0.0, 0.0, 0.5))])   # 0.7 tall
    assert _service(min_height=0.5).score(pts, valid).positive[0]
    assert not _service(min_height=0.8).score(pts, valid).positive[0]


def test_side_check_rejects_candidates_cut_by_the_container_side():
    """`rl.reward.side`: with the points relative to the container's axis, a sphere whose points
    crowd against the side (radius C_d from `states`) is negative before marching cubes; the same
    sphere in a wider container passes; without states the check cannot run and says so."""
    from priors.side_cut import side_share
    from src.core.errors import GrabsError

    rng = np.random.default_rng(6)
    pts, valid = _batch([_sphere(rng, 400, centre=(0.4, 0.0, 0.5))])     # x from 0.05 to 0.75
    wide, tight = np.array([[0.0, 0.0, 1.2]]), np.array([[0.0, 0.0, 0.76]])
    side = _service(side_margin=0.05, side_share=0.05)
    assert side.score(pts, valid, states=wide).positive[0]
    s = side.score(pts, valid, states=tight)
    assert not s.positive[0] and s.mask[0].any() and side.reconstructions == 1   # the tight one never reconstructed
    assert _service().score(pts, valid, states=tight).positive[0]                 # the paper's verdict keeps it
    share = side_share(pts[0], 0.76, 0.05)
    assert 0.05 < share < 0.3 and side_share(pts[0], 1.2, 0.05) == 0.0 and side_share(np.zeros((0, 3)), 1.0, 0.1) == 0.0
    with pytest.raises(GrabsError, match="side check .* needs the containers' states"):
        side.score(pts, valid)


def test_split_check_rejects_two_objects_apart_and_keeps_one():
    """`rl.reward.split`: points in two pieces (the second >= share) are negative before marching
    cubes; one object passes; the pieces are measured in the candidate's own point spacings."""
    from src.geometry.pieces import second_piece_share

    rng = np.random.default_rng(5)
    one = _sphere(rng, 400, centre=(0.0, 0.0, 0.5))
    assert _service(split_share=0.2, split_gap=3.0).score(*_batch([one])).positive[0]
    caps = _sphere(rng, 1000, centre=(0.0, 0.0, 0.5))
    caps = caps[np.abs(caps[:, 2] - 0.5) > 0.2]                 # two caps of one sphere, 0.4 apart: two pieces
    plain, split = _service(), _service(split_share=0.2, split_gap=3.0)
    plain.score(*_batch([caps]))
    assert plain.reconstructions == 1                           # a candidate for the Chamfer test ...
    s = split.score(*_batch([caps]))
    assert not s.positive[0] and s.mask[0].any() and split.reconstructions == 0   # ... negative before it
    big, small = _sphere(rng, 700, r=0.3, centre=(0, 0, 0)), _sphere(rng, 300, r=0.15, centre=(1.0, 0, 0))
    both = np.concatenate([big, small])
    assert second_piece_share(both, 3.0) == pytest.approx(0.3)
    assert second_piece_share(both[rng.permutation(1000)[:250]], 3.0) == pytest.approx(0.3, abs=0.05)  # sparser: same
    assert second_piece_share(big, 3.0) < 0.01 and second_piece_share(np.zeros((10, 3)), 3.0) == 0.0   # stray points


def test_input_scale_maps_scene_units_to_the_priors(rng):
    # a sphere 4x too big for the grid is reconstructed once scaled: by a number, or by each set's extent
    small, big = _sphere(rng, 400, r=0.35), _sphere(rng, 400, r=1.4)
    paper = _service().score(*_batch([small, big]))
    assert paper.positive[0] and not paper.positive[1]        # the grid spans +-0.6: no surface of radius 1.4
    scaled = _service(input_scale=0.25).score(*_batch([big]))
    assert scaled.positive[0]
    np.testing.assert_allclose(scaled.chamfer[0], paper.chamfer[0], rtol=0.5)
    extent = _service(input_scale="extent", grid_extent=0.75, grid_resolution=48, chamfer_threshold=0.1).score(
        *_batch([small, big]))   # 400 points on a sphere of radius 0.5 lie sparser: δ_c at that size
    assert extent.positive.all()                              # both are spheres of diameter 1 to the prior
    np.testing.assert_allclose(extent.chamfer[0], extent.chamfer[1], rtol=0.5)


def test_input_scale_is_validated():
    from src.core.config import load_config
    from src.core.errors import GrabsError

    cfg = load_config([])
    assert VerdictSettings.from_config(cfg.prior, cfg.data).input_scale == 1.0
    for bad in (0, -1.0, "metres", True):
        with pytest.raises(GrabsError, match="input_scale"):
            VerdictSettings.from_config(OmegaConf.merge(cfg.prior, {"objectness": {"input_scale": bad}}), cfg.data)
