"""Stray points do not move the network's frame, and scenes beyond its limits are one clear line
(segmentation/scene_frame.py)."""
from pathlib import Path

import numpy as np
import pytest
import torch

import segmentation.scene_frame as scene_frame
from segmentation.scene_frame import MAX_EXTENT, MAX_POINTS, robust_box, scene_relative_features
from src.core.errors import GrabsError
from src.data.scene import load_scene
from segmentation.bundle import load_seg_bundle
from src.segment import main as segment_main

ROOT = Path(__file__).resolve().parents[2]
ROOM, SEG = ROOT / "examples" / "synthetic_room.npz", ROOT / "weights" / "seg_synthetic.pt"


def _with_far_points(points: np.ndarray, n: int = 10, x: float = 1e6) -> np.ndarray:
    rng = np.random.default_rng(0)
    far = np.stack([np.full(n, x), rng.uniform(points[:, 1].min(), points[:, 1].max(), n),
                    rng.uniform(0, 1, n)], 1).astype(np.float32)
    return np.concatenate([points, far])


def test_the_robust_box_is_the_bounding_box_of_a_clean_scene_and_ignores_far_points():
    pts = torch.from_numpy(load_scene(ROOM).points)
    near, lo, hi = robust_box(pts)
    assert bool(near.all()) and torch.equal(lo, pts.min(0).values) and torch.equal(hi, pts.max(0).values)
    near, lo2, hi2 = robust_box(torch.from_numpy(_with_far_points(pts.numpy())))
    assert torch.equal(lo2, lo) and torch.equal(hi2, hi) and int((~near).sum()) == 10
    clean = scene_relative_features(pts, torch.zeros(len(pts), dtype=torch.int64), 1)
    noisy = scene_relative_features(torch.from_numpy(_with_far_points(pts.numpy())),
                                    torch.zeros(len(pts) + 10, dtype=torch.int64), 1)
    assert torch.equal(noisy[: len(pts)], clean)


def _masks(model, points):
    torch.manual_seed(0)
    with torch.no_grad():
        masks, _ = model.segment(torch.from_numpy(points))
    return masks.numpy()


def _best_iou(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """For each mask of a (K, N), its best IoU with a mask of b (L, N)."""
    inter = a.astype(np.float64) @ b.T.astype(np.float64)
    return (inter / np.maximum(a.sum(1)[:, None] + b.sum(1)[None] - inter, 1)).max(1)


def test_ten_far_outliers_leave_the_masks_of_the_shipped_network_as_they_were():
    model, _ = load_seg_bundle(SEG)
    pts = load_scene(ROOM).points
    assert len(pts) == 20000
    clean = _masks(model, pts)
    noisy = _masks(model, _with_far_points(pts))[:, : len(pts)]
    noisy = noisy[noisy.any(1)]                          # a mask of stray points alone has none of the room
    assert len(clean) >= 4
    assert _best_iou(clean, noisy).min() >= 0.95 and _best_iou(noisy, clean).min() >= 0.95


def test_a_room_stretched_beyond_the_extent_limit_is_one_line(tmp_path, capsys):
    room = load_scene(ROOM)
    np.savez(tmp_path / "stretched.npz", points=room.points * np.array([1e5, 1, 1], np.float32))
    assert segment_main([str(tmp_path / "stretched.npz"), "--ckpt", str(SEG), "--out", str(tmp_path / "o"),
                         "--no-progress"]) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "stretched.npz" in err[0]
    assert f"spans 4.502e+05 m along x (its 1st-99th percentile box), more than the {MAX_EXTENT:g} m" in err[0]
    assert not list((tmp_path / "o").glob("stretched*"))


def test_more_points_than_the_limit_is_one_line_before_the_network_runs(tmp_path, capsys, monkeypatch):
    with pytest.raises(GrabsError, match=f"scene has {MAX_POINTS + 1} points, more than the {MAX_POINTS}"):
        scene_relative_features(torch.zeros(MAX_POINTS + 1, 3), torch.zeros(MAX_POINTS + 1, dtype=torch.int64), 1)
    monkeypatch.setattr(scene_frame, "MAX_POINTS", 1000)          # the same path at a size a test can afford
    assert segment_main([str(ROOM), "--ckpt", str(SEG), "--out", str(tmp_path / "o"), "--no-progress"]) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "scene has 20000 points, more than the 1000 the network handles" in err[0]
