import numpy as np
import pytest

from src.core.config import load_config
from src.data.object_store import ObjectStore
from src.data.procedural_classes import CATEGORIES
from src.data.rooms import generate_room


@pytest.fixture(scope="module")
def room_cfg():
    return load_config([])  # paper room settings: 20000 points, 4-8 objects


@pytest.fixture(scope="module")
def test_rooms(room_cfg):
    store = ObjectStore(room_cfg.data, 0)
    return [generate_room(store, room_cfg.data, "test", i) for i in range(5)]  # ~30 objects: every class drawn


def test_same_seed_same_room(room_cfg):
    a = generate_room(ObjectStore(room_cfg.data, 5), room_cfg.data, "train", 3)
    b = generate_room(ObjectStore(room_cfg.data, 5), room_cfg.data, "train", 3)
    assert np.array_equal(a.points, b.points) and np.array_equal(a.instance, b.instance)
    assert a.meta == b.meta
    c = generate_room(ObjectStore(room_cfg.data, 6), room_cfg.data, "train", 3)
    assert not np.array_equal(a.points, c.points)


@pytest.mark.slow
def test_five_test_rooms_follow_the_recipe(test_rooms):
    seen = set()
    for room in test_rooms:
        objects = room.meta["objects"]
        assert 4 <= len(objects) <= 8
        assert room.points.shape == (20000, 3) and room.points.dtype == np.float32
        assert room.instance.dtype == np.int32 and room.semantic.dtype == np.int32
        assert all(o["split"] == "test" for o in objects)  # no train object in a test room
        seen.update(o["category"] for o in objects)
        # background: floor at z = 0 and four walls at the ground's edges
        bg = room.points[room.instance == 0]
        length, width = room.meta["ground"]
        assert 0.6 - 1e-9 <= width / length <= 1.0
        assert (np.abs(bg[:, 2]) < 1e-6).mean() > 0.2
        for axis, half in ((0, length / 2), (1, width / 2)):
            for side in (-1, 1):
                assert (np.abs(bg[:, axis] - side * half) < 1e-6).sum() > 50
        assert (room.semantic[room.instance == 0] == 0).all()
        # each object: its own points, its category, xy boxes pairwise disjoint and inside the room
        boxes = [np.array(o["bbox_xy"]) for o in objects]
        for i, o in enumerate(objects):
            mask = room.instance == o["instance"]
            assert mask.sum() > 0 and (room.semantic[mask] == o["category_id"]).all()
            pts = room.points[mask]
            assert (pts[:, :2] >= boxes[i][0] - 1e-6).all() and (pts[:, :2] <= boxes[i][1] + 1e-6).all()
            assert pts[:, 2].min() >= -1e-6
            for j in range(i):
                overlap = (boxes[i][0] < boxes[j][1]).all() and (boxes[j][0] < boxes[i][1]).all()
                assert not overlap
        assert set(np.unique(room.instance)) == {0, *[o["instance"] for o in objects]}
    assert seen == set(CATEGORIES)


def test_objects_have_unit_size(test_rooms):
    room = test_rooms[0]
    for o in room.meta["objects"]:
        assert o["scale"] == 1.0
        pts = room.points[room.instance == o["instance"]]
        from src.data.primitives import rotation_zyx

        local = (pts - np.array(o["translation"])) @ rotation_zyx(o["yaw"])
        assert (local.max(0) - local.min(0)).max() <= 1.0 + 1e-5


def test_rooms_can_draw_from_another_object_pool():
    cfg = load_config(["data.rooms.object_splits.train=val"])  # the paper's choice for training rooms
    room = generate_room(ObjectStore(cfg.data, 0), cfg.data, "train", 0)
    assert {o["split"] for o in room.meta["objects"]} == {"val"}
