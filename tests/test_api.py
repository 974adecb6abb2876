"""The Python API (`from src import segment, segment_files`): the CLI's masks, one load per bundle, one-line errors."""
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import src.api as api
from src import Segmentation, segment, segment_files
from src.core.errors import GrabsError
from src.data.scene import load_scene
from src.segment import main as segment_main

ROOT = Path(__file__).resolve().parents[1]
EXAMPLE = ROOT / "examples" / "synthetic_room.npz"


def cli_result(tmp_path, source, *ckpt):
    assert segment_main([str(source), *ckpt, "--out", str(tmp_path), "--no-pictures", "--no-progress"]) == 0
    with np.load(tmp_path / f"{Path(source).stem}.npz") as z:
        return z["masks"], z["scores"]


@pytest.mark.parametrize("bundle", ["tiny", "shipped"])
def test_api_masks_equal_the_cli_output(bundle, tiny_seg_bundle, tmp_path):
    ckpt = tiny_seg_bundle if bundle == "tiny" else None           # None: the shipped weights/seg_synthetic.pt
    masks, scores = cli_result(tmp_path, EXAMPLE, *(["--ckpt", str(ckpt)] if ckpt else []))
    scene = load_scene(EXAMPLE, labels_required=False)
    result = segment(scene.points, scene.colors, ckpt=ckpt)
    assert isinstance(result, Segmentation) and result.masks.dtype == bool and result.scores.dtype == np.float32
    assert result.masks.shape == (len(result.scores), len(scene.points)) and len(result.scores) > 0
    assert np.array_equal(result.masks, masks) and np.array_equal(result.scores, scores)
    assert np.all(result.scores[:-1] >= result.scores[1:])


def test_segment_files_yields_each_scene_as_the_api_segments_it(tiny_seg_bundle, tmp_path):
    np.savez(tmp_path / "small.npz", points=load_scene(EXAMPLE, labels_required=False).points[:3000])
    out = list(segment_files([EXAMPLE, tmp_path], ckpt=tiny_seg_bundle))
    assert [scene.scene_id for scene, _ in out] == ["synthetic_room", "small"]
    for scene, result in out:
        again = segment(scene.points, ckpt=tiny_seg_bundle)
        assert np.array_equal(result.masks, again.masks) and np.array_equal(result.scores, again.scores)
    assert (out[0][0].instance > 0).any()                         # the example room's labels come along
    with pytest.raises(GrabsError, match="input not found"):
        list(segment_files([tmp_path / "missing.npz"], ckpt=tiny_seg_bundle))


def test_the_model_is_loaded_once_per_bundle_and_device(tiny_seg_bundle):
    first = api.load_model(tiny_seg_bundle)
    misses = api._cached_model.cache_info().misses
    assert api.load_model(str(tiny_seg_bundle))[0] is first[0]
    assert api.load_model(tiny_seg_bundle, "cpu")[0] is first[0]
    assert api._cached_model.cache_info().misses == misses
    assert api.load_model(tiny_seg_bundle, inference={"nms_iou": 0.5})[0] is not first[0]


@pytest.mark.parametrize("points, colors, message", [
    (np.zeros((5, 2)), None, r"points have shape \(5, 2\), expected \(N, 3\)"),
    (np.zeros((0, 3)), None, "the point cloud is empty"),
    (np.array([[0, 0, np.nan]] * 4), None, "4 of 4 points are NaN"),
    ([["a", "b", "c"]], None, "must be numeric arrays"),
    (np.zeros((4, 3)), np.zeros((3, 3)), r"colors have shape \(3, 3\), expected \(4, 3\)"),
])
def test_bad_points_are_one_line_errors(points, colors, message, tiny_seg_bundle):
    with pytest.raises(GrabsError, match=message) as err:
        segment(points, colors, ckpt=tiny_seg_bundle)
    assert "\n" not in str(err.value)


def test_a_missing_checkpoint_or_shipped_model_is_one_line(tmp_path, monkeypatch):
    with pytest.raises(GrabsError, match="checkpoint not found"):
        segment(np.zeros((10, 3)), ckpt=tmp_path / "nope.pt")
    monkeypatch.setattr(api, "SHIPPED_SEG", "weights/not_shipped.pt")
    with pytest.raises(GrabsError, match="not in this install: take it from the weights/ folder") as err:
        segment(np.zeros((10, 3)))
    assert "\n" not in str(err.value)


def test_import_src_loads_no_torch():
    code = "import sys, src; from src import segment; assert 'torch' not in sys.modules; print(segment.__doc__[:7])"
    run = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True, check=True)
    assert run.stdout.strip() == "Segment"
