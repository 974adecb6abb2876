"""A rollout carries what makes its blocks: with the scene's points they are the env's blocks exactly."""
import math

import numpy as np
import pytest
import torch

from envs.blocks import read_blocks
from envs.container_env import ContainerEnv
from envs.structure import StructurePlanes, plane_mask
from tests.envs.test_structure import _walled_room


@pytest.mark.parametrize("options", [{}, {"floor_margin": 0.02, "max_height": 1.0},
                                     {"structure": StructurePlanes(max_planes=6), "floor_margin": 0.02}])
def test_an_observation_gives_back_the_envs_blocks(options):
    rooms = [_walled_room(0), _walled_room(1)]
    env = ContainerEnv(rooms, n_agents=5, n_points=128, **{"max_height": None, **options})
    for _ in range(2):                                     # two scenes
        td = env.reset()
        blocks = read_blocks(td["blocks"], env.scene.points)
        valid = env.block_valid
        assert torch.equal(blocks.valid, valid)
        assert torch.equal(torch.where(valid, blocks.index, 0), torch.where(valid, env.block_index, 0))
        assert blocks.floor == env.floor and blocks.max_height == env.max_height
    planes = td["blocks", "planes"]
    assert planes.shape == (5, 6 if "structure" in options else 0, 4)
    assert td["blocks", "anchor"].dtype == torch.float32 and torch.equal(td["blocks", "anchor"], env.anchors)
    if "structure" not in options:
        assert math.isnan(float(td["blocks", "plane_distance"][0]))


def test_the_fitted_planes_give_back_the_points_the_fit_took():
    room, s = _walled_room(), StructurePlanes()
    planes = s.fit(room.points, seed=3)
    assert planes.shape[1] == 4 and 1 <= len(planes) <= s.max_planes
    np.testing.assert_allclose(np.linalg.norm(planes[:, :3], axis=1), 1.0)
    taken = np.zeros(room.num_points, bool)                # as the fit takes them: each plane from the rest
    for plane in planes:
        rest = np.flatnonzero(~taken)
        taken[rest[plane_mask(room.points[rest], plane[None], s.distance)]] = True
    assert np.array_equal(plane_mask(room.points, planes, s.distance), taken)
    assert np.array_equal(s.mask(room.points, seed=3), taken)
    assert not plane_mask(room.points, np.zeros((0, 4)), s.distance).any()
