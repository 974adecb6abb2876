import math

import numpy as np
import pytest
import torch

from src.geometry.point_ops import ball_query, farthest_point_sample, gather
from priors.rotation import canonicalise, euler_to_matrix, random_angles, rotate, wrap_angle


def fps_reference(xyz: np.ndarray, m: int) -> list[int]:
    chosen = [0]
    dist = np.full(len(xyz), np.inf)
    for _ in range(m - 1):
        dist = np.minimum(dist, ((xyz - xyz[chosen[-1]]) ** 2).sum(1))
        chosen.append(int(dist.argmax()))
    return chosen


@pytest.mark.parametrize("n, m", [(10, 1), (50, 7), (200, 64), (33, 33)])
def test_fps_matches_brute_force(n, m):
    g = torch.Generator().manual_seed(n)
    xyz = torch.rand(3, n, 3, generator=g)
    idx = farthest_point_sample(xyz, m)
    for b in range(3):
        assert idx[b].tolist() == fps_reference(xyz[b].numpy().astype(np.float64), m)


def test_fps_wide_batch_equals_each_cloud_alone():
    """Wide batches take other ops than one cloud (faster there): the same picks, ties included."""
    g = torch.Generator().manual_seed(3)
    xyz = (torch.rand(12, 1024, 3, generator=g) * 8).round() / 8   # a coarse lattice: many equal distances
    valid = torch.rand(12, 1024, generator=g) > 0.25
    idx = farthest_point_sample(xyz, 128, valid)
    for b in range(12):
        assert torch.equal(idx[b], farthest_point_sample(xyz[b:b + 1], 128, valid[b:b + 1])[0])
    first = farthest_point_sample(xyz[:, :200], 50)[0]              # narrow: as the brute-force loop
    assert first.tolist() == fps_reference(xyz[0, :200].numpy().astype(np.float64), 50)


def test_fps_never_picks_padding():
    xyz = torch.rand(2, 40, 3)
    valid = torch.zeros(2, 40, dtype=torch.bool)
    valid[0, 5:30] = True
    valid[1, :] = True
    idx = farthest_point_sample(xyz, 10, valid)
    assert valid[0, idx[0]].all() and len(set(idx[0].tolist())) == 10


def ball_reference(xyz, centres, r, k):
    out = []
    for c in centres:
        d2 = ((xyz - c) ** 2).sum(1)
        inside = [i for i in range(len(xyz)) if d2[i] <= r * r][:k]
        if not inside:
            inside = [int(d2.argmin())]
        out.append(inside + [inside[0]] * (k - len(inside)))
    return out


@pytest.mark.parametrize("n, m, r, k", [(30, 5, 0.2, 4), (100, 10, 0.35, 16), (64, 8, 0.05, 8), (20, 3, 2.0, 32)])
def test_ball_query_matches_brute_force(n, m, r, k):
    g = torch.Generator().manual_seed(m)
    xyz = torch.rand(2, n, 3, generator=g, dtype=torch.float64)
    centres = torch.rand(2, m, 3, generator=g, dtype=torch.float64)
    idx = ball_query(xyz, centres, r, k)
    assert idx.shape == (2, m, k)
    for b in range(2):
        assert idx[b].tolist() == ball_reference(xyz[b].numpy(), centres[b].numpy(), r, k)


def test_gather_shapes():
    x = torch.arange(2 * 5 * 3, dtype=torch.float32).reshape(2, 5, 3)
    idx = torch.tensor([[[0, 1], [4, 4]], [[2, 3], [0, 0]]])
    out = gather(x, idx)
    assert out.shape == (2, 2, 2, 3) and torch.equal(out[1, 0, 1], x[1, 3])


def test_rotation_conventions():
    g = torch.Generator().manual_seed(0)
    angles = random_angles(16, g, 15.0)
    assert angles[:, 0].abs().max() <= math.pi and angles[:, 1:].abs().max() <= math.radians(15) + 1e-6
    r = euler_to_matrix(angles)
    assert torch.allclose(r @ r.transpose(-1, -2), torch.eye(3).expand(16, 3, 3), atol=1e-6)
    x = torch.rand(16, 100, 3, generator=g)
    assert torch.allclose(canonicalise(rotate(x, angles), angles), x, atol=1e-6)
    # same convention as the data package's rotation_zyx
    from src.data.primitives import rotation_zyx

    a = angles[3].double()
    assert np.allclose(euler_to_matrix(a).numpy(), rotation_zyx(*a.tolist()))
    assert torch.allclose(wrap_angle(torch.tensor([math.pi, -math.pi, 3 * math.pi / 2, 0.1])),
                          torch.tensor([-math.pi, -math.pi, -math.pi / 2, 0.1]))
