"""The grid decoder option (`prior.decoder.kind=grid`): off in the paper's config, row-independent,
exact under the coarse-to-fine grid and able to fit SDFs (trained into a bundle: test_voxel_encoder.py)."""
import numpy as np
import pytest
import torch

from priors.build import build_shape_prior
from priors.coarse_to_fine import sdf_volume_coarse_to_fine, sdf_volume_dense
from priors.grid_decoder import GridSDFDecoder
from priors.sdf_decoder import SDFDecoder
from src.core.config import load_config
from src.core.errors import GrabsError


def test_the_paper_keeps_the_mlp_decoder():
    for overrides in (["prior=vae"], ["experiment=paper"]):
        p = load_config(overrides).prior
        assert p.decoder.kind == "mlp" and isinstance(build_shape_prior(p).decoder, SDFDecoder)
    grid = build_shape_prior(load_config(["experiment=smoke", "prior.decoder.kind=grid",
                                          "prior.decoder.grid.resolution=8"]).prior).decoder
    assert isinstance(grid, GridSDFDecoder) and len(grid.upsample) == 1  # 4 -> 8


@pytest.mark.parametrize("overrides,error", [(["prior.decoder.kind=voxels"], ValueError),
                                             (["prior.decoder.kind=grid", "prior.decoder.grid.resolution=12"], GrabsError)])   # refused as the config is read
def test_bad_decoder_settings_are_named(overrides, error):
    with pytest.raises(error, match="prior.decoder"):
        build_shape_prior(load_config(["experiment=smoke", *overrides]).prior)


@torch.no_grad()
def test_each_shape_gets_its_batch_of_one_bits():
    torch.manual_seed(0)
    dec = GridSDFDecoder(16, width=32, n_blocks=2, fourier_frequencies=2, resolution=16, channels=8).eval()
    z, q = torch.randn(9, 16), torch.rand(9, 1024, 3) * 1.8 - 0.9  # queries beyond the grid read its border
    cond, sdf = dec.condition(z), dec(z, q)
    assert cond.shape == (9, 8, 16, 16, 16) and sdf.shape == (9, 1024) and torch.isfinite(sdf).all()
    for i in (0, 4, 8):
        one = slice(i, i + 1)
        assert torch.equal(cond[one], dec.condition(z[one]))
        assert torch.equal(sdf[one], dec(z[one], q[one]))


@torch.no_grad()
def test_queries_read_the_grid_where_they_are():
    """A query's feature is the grid's at its own position: moving one grid node's feature
    changes the SDF only at queries within one cell of that node."""
    torch.manual_seed(1)
    dec = GridSDFDecoder(8, width=16, n_blocks=1, resolution=8, channels=4, extent=1.0).eval()
    c = dec.condition(torch.randn(1, 8))
    q = torch.rand(1, 4000, 3) * 2 - 1
    bumped = c.clone()
    bumped[0, :, 6, 2, 1] += 5.0                      # node (D=6, H=2, W=1): x, y, z = W, H, D
    node = torch.tensor([1, 2, 6]) / 7 * 2 - 1        # its (x, y, z) position on align_corners nodes
    changed = (dec.from_condition(bumped, q) != dec.from_condition(c, q))[0]
    near = ((q[0] - node).abs() < 2 / 7).all(-1)
    assert changed.any() and not (changed & ~near).any()


def _fit(dec, z, q, target, steps):
    """Adam steps of the L1 of dec(z, q) (B, Q) against target (B, Q) -> the last loss."""
    opt = torch.optim.Adam(dec.parameters(), 3e-3)
    for _ in range(steps):
        loss = (dec(z, q) - target).abs().mean()
        opt.zero_grad()
        loss.backward()
        opt.step()
    return float(loss.detach())


def _fit_spheres(dec, z, radii, steps=150):
    """A few steps towards sphere SDFs: a field with a level set and SDF-like slopes."""
    q = torch.rand(len(z), 2000, 3) * 1.6 - 0.8
    _fit(dec, z, q, q.norm(dim=-1) - torch.tensor(radii)[:, None], steps)
    return dec.eval()


def test_coarse_to_fine_grid_is_exact_for_the_grid_decoder():
    torch.manual_seed(0)
    z = torch.randn(3, 8)
    dec = _fit_spheres(GridSDFDecoder(8, width=32, n_blocks=2, fourier_frequencies=2, resolution=8, channels=8,
                                      extent=1.0), z, [0.3, 0.4, 0.5])
    with torch.no_grad():
        c = dec.condition(z)
    x = (torch.rand(3, 20000, 3) * 1.6 - 0.8).requires_grad_()
    g, = torch.autograd.grad(dec.from_condition(c, x).sum(), x)
    lip = 2.0 * float(g.norm(dim=-1).max())
    with torch.no_grad():
        dense = sdf_volume_dense(dec.from_condition, c, 24, 0.8)
        vol, st = sdf_volume_coarse_to_fine(dec.from_condition, c, 24, 0.8, coarse_resolution=4, lipschitz=lip)
    assert ((dense < 0).any() and (dense > 0).any())
    m = st["evaluated_mask"]
    # evaluated nodes: the dense values (a GEMM over another number of rows may round the last bit)
    np.testing.assert_allclose(vol[m], dense[m], rtol=0, atol=1e-6)
    assert st["fraction"] < 1.0
    np.testing.assert_array_equal(np.sign(vol), np.sign(dense))


def test_grid_decoder_fits_two_shapes():
    """Two codes, a sphere and a cube: 200 Adam steps bring the L1 far below the zero field's."""
    torch.manual_seed(0)
    dec = GridSDFDecoder(8, width=32, n_blocks=1, fourier_frequencies=2, resolution=8, channels=8, extent=0.6)
    z = torch.randn(2, 8)
    q = torch.rand(2, 2000, 3) * 1.2 - 0.6
    target = torch.stack([q[0].norm(dim=-1) - 0.35, (q[1].abs() - 0.3).clamp_min(0).norm(dim=-1)
                          + (q[1].abs() - 0.3).max(-1).values.clamp_max(0)])
    assert _fit(dec, z, q, target, 200) < 0.1 * float(target.abs().mean())
    with torch.no_grad():
        assert ((dec(z, q) < 0) == (target < 0)).float().mean() > 0.95
