"""Colour as an input of the segmentation network (seg.backbone.colour) and painted synthetic rooms
(data.rooms.colours)."""
import numpy as np
import pytest
import torch

from segmentation.backbone import with_colour_inputs
from segmentation.build import build_model
from segmentation.bundle import load_seg_bundle, write_seg_bundle
from src.core.config import load_config
from src.core.errors import GrabsError
from src.data.datasets import iter_scenes
from src.data.room_colours import room_colours
from src.data.rooms import room_params
from src.stages.seg import SegTrainer, train_seg


@pytest.fixture(scope="module")
def cache(smoke_rooms_cache):
    return smoke_rooms_cache  # tests/conftest.py


def _cfg(tmp_path, cache, *extra):
    return load_config(["experiment=smoke", f"data.cache_dir={cache}", f"run.root={tmp_path}", "run.name=r",
                        "seg.targets=gt", *extra])


def test_painted_rooms_match_per_class_and_keep_their_geometry(cache, tmp_path):
    plain = _cfg(tmp_path, cache)
    painted = _cfg(tmp_path, cache, "data.rooms.colours=per_class")
    assert room_params(plain.data) == room_params(painted.data)           # the same cached rooms
    scene = next(iter_scenes(painted.data, "train", 0))
    again = next(iter_scenes(painted.data, "train", 0))
    assert next(iter_scenes(plain.data, "train", 0)).colors is None
    assert scene.colors.shape == (scene.num_points, 3) and 0.0 <= scene.colors.min() and scene.colors.max() <= 1.0
    np.testing.assert_array_equal(scene.colors, again.colors)            # a function of the room
    means = {}
    for inst in np.unique(scene.instance[scene.instance > 0]):
        members = scene.instance == inst
        means.setdefault(int(np.bincount(scene.semantic[members]).argmax()), []).append(scene.colors[members].mean(0))
    for colours in means.values():       # one class, one colour (each object's brightness within 15%)
        hue = [c / max(c.sum(), 1e-6) for c in colours]
        assert np.abs(np.array(hue) - hue[0]).max() < 0.05
    with pytest.raises(GrabsError, match="data.rooms.colours must be null or one of per_class"):
        room_colours(scene, "rainbow")


def test_a_widened_geometry_network_segments_as_before(cache, tmp_path):
    cfg = _cfg(tmp_path, cache)
    torch.manual_seed(0)
    plain = build_model(cfg.seg, cfg.data).eval()
    coloured_cfg = _cfg(tmp_path, cache, "seg.backbone.colour=true")
    coloured = build_model(coloured_cfg.seg, coloured_cfg.data).eval()
    coloured.load_state_dict(with_colour_inputs(plain.state_dict(), coloured.backbone.in_dim))
    scene = next(iter_scenes(_cfg(tmp_path, cache, "data.rooms.colours=per_class").data, "test", 0))
    a, b = plain.segment_scene(scene), coloured.segment_scene(scene)
    assert torch.equal(a[0], b[0]) and torch.allclose(a[1], b[1])
    scene.colors = None
    with pytest.raises(GrabsError, match="reads colours .* and a scene has none"):
        coloured.segment_scene(scene)


def test_colour_training_needs_coloured_rooms_and_fine_tunes_a_geometry_bundle(cache, tmp_path):
    with pytest.raises(GrabsError, match="seg.backbone.colour needs coloured scenes"):
        SegTrainer(_cfg(tmp_path, cache, "seg.backbone.colour=true"), tmp_path / "bare")
    plain = _cfg(tmp_path, cache)
    start = write_seg_bundle(tmp_path / "start.pt", plain, build_model(plain.seg, plain.data), "gt")
    cfg = _cfg(tmp_path, cache, "seg.backbone.colour=true", "data.rooms.colours=per_class", f"seg.init_from={start}")
    trainer = SegTrainer(cfg, tmp_path / "r")
    stem = trainer.model.state_dict()["backbone.stem.weight"]
    assert stem.shape[1] == 7 and torch.count_nonzero(stem[:, 4:]) == 0   # colour weights start at zero
    train_seg(cfg, tmp_path / "r")
    model, payload = load_seg_bundle(tmp_path / "r")
    assert model.colour and payload["seg_cfg"]["backbone"]["colour"] is True
    assert torch.count_nonzero(model.state_dict()["backbone.stem.weight"][:, 4:]) > 0
