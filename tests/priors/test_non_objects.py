"""Non-object sets for the verdict's evaluation: room crops really are background / mixed."""
import numpy as np
import pytest
from scipy.spatial import cKDTree

from priors.non_objects import floor_or_wall, scene_crop
from src.core.config import load_config
from src.data.object_store import ObjectStore
from src.data.rooms import generate_room


@pytest.fixture(scope="module")
def world(tmp_path_factory):
    cfg = load_config(["experiment=smoke", f"data.cache_dir={tmp_path_factory.mktemp('cache')}"])
    return cfg.data, ObjectStore(cfg.data, 0, cfg.data.cache_dir)


def _instances_of(points, room):
    d, i = cKDTree(room.points).query(points)
    assert np.all(d == 0)  # every point is a point of that room
    return room.instance[i]


def test_floor_or_wall_crops_hold_no_object_point(world):
    data_cfg, store = world
    for index in range(3):
        pts = floor_or_wall(store, data_cfg, np.random.default_rng(index), 256, index)
        assert pts.shape == (256, 3)
        assert not _instances_of(pts, generate_room(store, data_cfg, "test", 20_000 + index)).any()


def test_scene_crops_are_mixed(world):
    data_cfg, store = world
    pts = scene_crop(store, data_cfg, np.random.default_rng(0), 256, 0)
    ids = _instances_of(pts, generate_room(store, data_cfg, "test", 10_000))
    assert np.bincount(ids).max() / len(ids) < 0.75  # sampled from a crop where no instance holds 60%
