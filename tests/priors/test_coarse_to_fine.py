import numpy as np
import pytest
import torch

from priors.coarse_to_fine import _lattice, sdf_volume_coarse_to_fine, sdf_volume_dense
from priors.encoder import PointEncoder
from priors.shape_prior import ShapePrior
from src.geometry.mesh_extraction import mesh_from_volume

EXTENT = 0.55


def sphere(z, q):
    """z (B, 4) = centre xyz, radius."""
    return (q - z[:, None, :3]).norm(dim=-1) - z[:, 3:4]


def box(z, q):
    """Exact (1-Lipschitz) box SDF; z (B, 3) half sizes."""
    d = q.abs() - z[:, None, :]
    return d.clamp(min=0).norm(dim=-1) + d.max(dim=-1).values.clamp(max=0)


def two_spheres(z, q):
    """Union of two spheres of radius z[:, 0] at +-0.2 on x."""
    off = torch.tensor([0.2, 0.0, 0.0])
    return torch.minimum((q - off).norm(dim=-1), (q + off).norm(dim=-1)) - z[:, :1]


def assert_same_mesh(dense, c2f, atol=0.0):
    a, b = mesh_from_volume(dense, EXTENT), mesh_from_volume(c2f, EXTENT)
    assert len(a.faces) > 0
    np.testing.assert_array_equal(a.faces, b.faces)
    np.testing.assert_allclose(a.vertices, b.vertices, rtol=0, atol=atol)
    np.testing.assert_allclose(a.vertex_normals, b.vertex_normals, rtol=0, atol=max(atol, 1e-6) * 10)


CASES = [
    (sphere, torch.tensor([[0.0, 0.0, 0.0, 0.3], [0.05, -0.1, 0.02, 0.42], [0.1, 0.1, -0.1, 0.08]])),
    (box, torch.tensor([[0.3, 0.2, 0.1], [0.45, 0.45, 0.45], [0.05, 0.3, 0.25]])),
    (two_spheres, torch.tensor([[0.15], [0.25], [0.3]])),
]


@pytest.mark.parametrize("resolution", [17, 32, 33])
@pytest.mark.parametrize("fn,z", CASES, ids=["sphere", "box", "two_spheres"])
def test_analytic_sdfs_match_dense_bitwise_and_mesh(fn, z, resolution):
    dense = sdf_volume_dense(fn, z, resolution, EXTENT)
    vol, st = sdf_volume_coarse_to_fine(fn, z, resolution, EXTENT, coarse_resolution=5)
    m = st["evaluated_mask"]
    assert vol.shape == dense.shape == (len(z),) + (resolution,) * 3 and vol.dtype == np.float32
    np.testing.assert_array_equal(vol[m], dense[m])           # tolerance 0: same inputs, same values
    assert np.all(np.sign(vol) == np.sign(dense)) and np.all(vol != 0)
    assert st["levels"][-1] == 1 and st["evaluated"].tolist() == m.reshape(len(z), -1).sum(1).tolist()
    for b in range(len(z)):
        assert_same_mesh(dense[b], vol[b])
    if resolution >= 32:
        assert st["fraction"] < 0.6                           # it actually skips work


@pytest.mark.parametrize("packing", ["pad", "ragged"])
def test_batched_equals_per_shape(packing):
    fn, z = CASES[0]
    vol, st = sdf_volume_coarse_to_fine(fn, z, 32, EXTENT, chunk=1000, packing=packing)  # several calls
    for b in range(len(z)):
        one, st1 = sdf_volume_coarse_to_fine(fn, z[b:b + 1], 32, EXTENT, packing="pad")
        np.testing.assert_array_equal(one[0], vol[b])
        assert st1["evaluated"][0] == st["evaluated"][b]
    if packing == "pad":
        assert st["queries_sent"] >= st["evaluated"].max() * len(z)   # padded to the longest list
    else:
        assert st["queries_sent"] == st["evaluated"].sum()             # no padding
    with pytest.raises(ValueError):
        sdf_volume_coarse_to_fine(fn, z, 32, EXTENT, packing="zip")


def test_lattice_always_ends_on_the_last_node():
    assert _lattice(32, 4).tolist() == [0, 4, 8, 12, 16, 20, 24, 28, 31]
    assert _lattice(33, 8).tolist() == [0, 8, 16, 24, 32]
    _, st = sdf_volume_coarse_to_fine(sphere, CASES[0][1][:1], 32, EXTENT, coarse_resolution=9)
    assert st["levels"] == [4, 2, 1]
    with pytest.raises(ValueError):
        sdf_volume_coarse_to_fine(sphere, CASES[0][1][:1], 32, EXTENT, coarse_step=3)


def test_degenerate_settings_are_dense():
    fn, z = CASES[1]
    dense = sdf_volume_dense(fn, z, 17, EXTENT)
    for kwargs in ({"coarse_step": 1}, {"lipschitz": float("inf")}):
        vol, st = sdf_volume_coarse_to_fine(fn, z, 17, EXTENT, **kwargs)
        np.testing.assert_array_equal(vol, dense)
        assert st["fraction"] == 1.0


def test_no_surface_gives_no_crossing_like_dense():
    z = torch.tensor([[0.0, 0.0, 0.0, 0.01]])                 # far smaller than a cell: no crossing
    z_out = torch.tensor([[2.0, 2.0, 2.0, 0.1]])              # outside the grid
    for zz in (z, z_out):
        vol, st = sdf_volume_coarse_to_fine(sphere, zz, 32, EXTENT)
        assert np.all(vol > 0) and not np.isnan(vol).any()
        with pytest.raises(ValueError):
            mesh_from_volume(vol[0], EXTENT)
    assert st["evaluated"][0] == 9 ** 3                       # the coarse lattice only


def test_nan_from_the_network_is_kept_not_hidden():
    def nan_sdf(z, q):
        v = sphere(z, q)
        return torch.where(q[..., 0] > 0.5, torch.nan, v)
    vol, _ = sdf_volume_coarse_to_fine(nan_sdf, CASES[0][1][:1], 17, EXTENT)
    dense = sdf_volume_dense(nan_sdf, CASES[0][1][:1], 17, EXTENT)
    np.testing.assert_array_equal(np.isnan(vol), np.isnan(dense))


def _random_prior(seed=0):
    torch.manual_seed(seed)
    prior = ShapePrior(PointEncoder([16], [0.3], [8], [16], 1, 16), latent_dim=8, width=32, n_blocks=2,
                       fourier_frequencies=2).eval()
    z = 0.5 * torch.randn(3, 8)
    with torch.no_grad():  # centre each shape's values so the level set crosses the grid
        q = (torch.rand(1, 4096, 3) * 2 - 1) * EXTENT
        prior.decoder.out.bias -= prior.sdf(z, q.expand(3, -1, -1)).median()
    return prior, z


def _lipschitz_estimate(prior, z, n=20000):
    q = ((torch.rand(len(z), n, 3) * 2 - 1) * EXTENT).requires_grad_()
    g, = torch.autograd.grad(prior.sdf(z, q).sum(), q)
    return float(g.norm(dim=-1).max())


def test_random_shape_prior_decoder_matches_dense():
    prior, z = _random_prior()
    lip = 2.0 * _lipschitz_estimate(prior, z)                 # sampled max gradient, with headroom
    dense = sdf_volume_dense(prior.sdf, z, 32, EXTENT)
    vol, st = sdf_volume_coarse_to_fine(prior.sdf, z, 32, EXTENT, coarse_resolution=5, lipschitz=lip)
    padded, _ = sdf_volume_coarse_to_fine(prior.sdf, z, 32, EXTENT, coarse_resolution=5, lipschitz=lip,
                                          packing="pad")
    m = st["evaluated_mask"]
    np.testing.assert_allclose(padded, vol, rtol=0, atol=1e-6)
    # a GEMM over a different number of rows may round the last bit differently (seen: ~2e-8)
    np.testing.assert_allclose(vol[m], dense[m], rtol=0, atol=1e-6)
    assert np.all(np.sign(vol) == np.sign(dense))
    for b in range(len(z)):
        if dense[b].min() < 0 < dense[b].max():
            assert_same_mesh(dense[b], vol[b], atol=1e-6)
    assert st["fraction"] < 1.0
