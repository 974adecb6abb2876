import numpy as np
import pytest

from src.core.config import load_config
from src.data.object_store import ObjectKey, ObjectStore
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


def test_scan_views_keep_only_what_a_camera_sees():
    from src.data.scan_views import room_cameras, visible_points

    rng = np.random.default_rng(0)
    sphere = rng.normal(size=(4000, 3))
    sphere /= np.linalg.norm(sphere, axis=1, keepdims=True)
    seen = visible_points(sphere, np.array([[0.0, 0.0, 5.0]]))
    assert seen[sphere[:, 2] > 0.3].mean() > 0.9 and not seen[sphere[:, 2] < -0.3].any()   # the far side is hidden
    cameras = room_cameras(rng, 6.0, 4.0, 2.5, 50)
    assert (np.abs(cameras[:, 0]) < 3.0).all() and (np.abs(cameras[:, 1]) < 2.0).all()
    assert ((cameras[:, 2] > 0) & (cameras[:, 2] < 2.5)).all()


def test_a_scan_like_room_hides_the_undersides(room_cfg):
    from omegaconf import OmegaConf

    data = OmegaConf.merge(room_cfg.data, {"rooms": {"scan_views": 3, "oversample": 4.0}})
    store = ObjectStore(data, 0)
    scan = generate_room(store, data, "train", 0)
    again = generate_room(ObjectStore(data, 0), data, "train", 0)
    assert np.array_equal(scan.points, again.points) and len(scan.points) == data.rooms.n_points
    full = generate_room(ObjectStore(room_cfg.data, 0), room_cfg.data, "train", 0)
    placement = lambda room: [{k: v for k, v in o.items() if k != "n_points"} for o in room.meta["objects"]]
    assert placement(scan) == placement(full)                       # the same room, seen by cameras
    for k in range(1, len(scan.meta["objects"]) + 1):               # an object's lowest tenth is mostly hidden
        def low_share(room):
            z = room.points[room.instance == k, 2]
            return np.mean(z < z.min() + 0.1 * (z.max() - z.min()))
        assert low_share(scan) <= low_share(full) + 0.05


def test_metric_rooms_hold_furniture_at_its_built_size(room_cfg):
    from omegaconf import OmegaConf
    from src.core.errors import GrabsError
    from src.data.rooms import _object_scale

    data = OmegaConf.merge(room_cfg.data, {"categories": ["bed", "table", "bookshelf"], "rooms": {
        "object_size": "metric", "ground_long_side": [6.0, 7.0], "wall_height": 2.5, "n_points": 8000}})
    store = ObjectStore(data, 0)
    room = generate_room(store, data, "train", 0)
    built = {"bed": (1.9, 2.4), "table": (0.7, 2.0), "bookshelf": (0.8, 2.1)}   # largest sides as the generators draw them
    for o in room.meta["objects"]:
        assert o["scale"] == store.shape(ObjectKey(o["category"], "train", o["index"])).extent
        assert built[o["category"]][0] <= o["scale"] <= built[o["category"]][1] + 0.1
    assert set(np.unique(room.semantic)) <= {0, 7, 9, 10}
    with pytest.raises(GrabsError, match="object_size=metric needs procedural objects"):
        _object_scale(object(), "metric")


def test_contact_places_objects_touching_and_facing_a_neighbour(room_cfg):
    from omegaconf import OmegaConf

    data = OmegaConf.merge(room_cfg.data, {"rooms": {"contact": 1.0, "ground_long_side": [6.0, 7.0], "n_points": 8000}})
    room = generate_room(ObjectStore(data, 0), data, "train", 1)
    boxes = [np.asarray(o["bbox_xy"]) for o in room.meta["objects"]]
    touching = 0
    for k, box in enumerate(boxes[1:], 1):
        for other in boxes[:k]:
            shared = [np.isclose(box[0][a], other[1][a]) or np.isclose(box[1][a], other[0][a]) for a in (0, 1)]
            spans = [box[0][1 - a] <= other[1][1 - a] and other[0][1 - a] <= box[1][1 - a] for a in (0, 1)]
            touching += any(s and t for s, t in zip(shared, spans))
    assert touching >= (len(boxes) - 1) // 2            # most found a side free (the rest went anywhere)
    yaws = [o["yaw"] for o in room.meta["objects"][1:]]
    assert any(np.isclose(np.mod(y, np.pi / 2), 0, atol=1e-9) or np.isclose(np.mod(y, np.pi / 2), np.pi / 2) for y in yaws)
