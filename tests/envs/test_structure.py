import numpy as np
import pytest

from envs.build import build_structure_planes
from envs.container_env import ContainerEnv
from envs.container_geometry import expand_mask
from envs.structure import StructurePlanes
from src.core.config import load_config
from src.data.scene import Scene


def _walled_room(seed=0):
    """A 4 x 3 floor, four 1.2-high walls and three 0.5 boxes standing 0.1 off the walls (1-3)."""
    rng = np.random.default_rng(seed)
    parts = [np.c_[rng.uniform(0, 4, (3000, 2)), np.zeros(3000)]]
    for x in (0.0, 4.0):
        parts.append(np.c_[np.full(800, x), rng.uniform(0, 3, 800), rng.uniform(0, 1.2, 800)])
    for y in (0.0, 3.0):
        parts.append(np.c_[rng.uniform(0, 4, 1000), np.full(1000, y), rng.uniform(0, 1.2, 1000)])
    inst = [np.zeros(sum(len(p) for p in parts), int)]
    for i, (x, y) in enumerate([(0.35, 1.0), (2.0, 2.65), (2.5, 1.2)], start=1):
        parts.append(np.c_[rng.uniform(x - 0.25, x + 0.25, 500), rng.uniform(y - 0.25, y + 0.25, 500),
                           rng.uniform(0.05, 0.55, 500)])
        inst.append(np.full(500, i))
    points = np.concatenate(parts).astype(np.float32)
    instance = np.concatenate(inst)
    return Scene(f"walled{seed}", points, instance, (instance > 0).astype(int))


def test_planes_are_the_floor_and_walls():
    room = _walled_room()
    planes = StructurePlanes(distance=0.02)
    mask = planes.mask(room.points, seed=3)
    background = room.instance == 0
    assert mask[background].mean() > 0.99          # floor and all four walls
    assert mask[~background].mean() < 0.01         # the boxes' own faces are too small to count
    assert np.array_equal(mask, planes.mask(room.points, seed=3))  # seeded: the same every time


def test_planes_of_a_generated_room_leave_the_objects():
    cfg = load_config(["experiment=smoke"])
    from src.data.object_store import ObjectStore
    from src.data.rooms import generate_room

    room = generate_room(ObjectStore(cfg.data, 0), cfg.data, "train", 0)
    mask = StructurePlanes().mask(room.points)
    background, on_floor = room.instance == 0, room.points[:, 2] < 0.02
    assert mask[background].mean() > 0.95
    assert mask[~background & ~on_floor].mean() < 0.05  # object points off the floor stay


def test_planes_are_a_pure_function_of_points_and_seed():
    """open3d's threaded RANSAC gave a second mask for the same points and seed on a quarter of the
    demo rooms; the RL stage inherited the departure. Repeat calls must agree exactly."""
    cfg = load_config(["experiment=smoke"])
    from src.data.object_store import ObjectStore
    from src.data.rooms import generate_room

    store, planes = ObjectStore(cfg.data, 0), StructurePlanes()
    for index in range(3):
        points = generate_room(store, cfg.data, "train", index).points
        first = planes.mask(points, seed=index)
        for _ in range(3):
            assert np.array_equal(first, planes.mask(points.copy(), seed=index))
    room = _walled_room()
    masks = [planes.mask(room.points, seed=seed) for seed in range(4)]
    assert all(m[room.instance == 0].mean() > 0.99 for m in masks)   # any seed finds floor and walls


def test_planes_reject_bad_input_and_settings():
    with pytest.raises(ValueError, match="finite"):
        StructurePlanes().mask(np.full((100, 3), np.nan))
    with pytest.raises(ValueError, match="settings"):
        StructurePlanes(distance=0.0)
    assert build_structure_planes(None) is None
    cfg = load_config(["experiment=smoke"]).rl.container.structure
    assert build_structure_planes(cfg) is None                      # off by default (the paper)


def test_env_containers_and_masks_leave_the_structure_out():
    room = _walled_room()
    env = ContainerEnv([room], n_agents=4, n_points=256, max_height=None, structure=StructurePlanes(),
                       floor_margin=0.02)
    td = env.reset()
    structure = ~env.holdable.numpy()
    idx = td["point_index"][td["valid"]].numpy()
    assert not structure[idx].any() and (room.instance[idx] > 0).all()
    # a candidate covering every sampled slot expands to the container's holdable points only
    for a in range(4):
        valid = td["valid"][a].numpy()
        block = env.block_index[a][env.block_valid[a]].numpy()
        got = expand_mask(room.points, block, td["state"][a].numpy(), env.floor, None,
                          td["point_index"][a].numpy()[valid], np.ones(int(valid.sum()), bool))
        assert len(got) and not structure[got].any()
    plain = ContainerEnv([room], n_agents=4, n_points=256, max_height=None)
    assert plain.reset()["valid"].any() and plain.holdable.all()


def test_config_turns_the_planes_on_in_the_built_env():
    from envs.build import make_env
    from priors.oracle import OraclePrior

    cfg = load_config(["experiment=smoke", "rl.container.structure.distance=0.03"])
    env = make_env(cfg, [_walled_room()], OraclePrior())
    assert env.base_env.structure == StructurePlanes(distance=0.03, min_fraction=0.05, min_extent=1.5, max_planes=8)
    env.reset()
    assert (~env.base_env.holdable.numpy())[_walled_room().instance == 0].mean() > 0.99
