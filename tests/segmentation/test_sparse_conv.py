"""Sparse convolutions against dense torch conv3d / conv_transpose3d on small random grids."""
import pytest
import torch
import torch.nn.functional as F

from segmentation.sparse_conv import SparseConv3d, SparseConvTranspose3d, SubmanifoldConv3d
from segmentation.sparse_tensor import SparseTensor, delinearise, linearise
from segmentation.voxelize import (batch_index_from_offset, collate, devoxelize, split_by_offset,
                                   voxel_mean, voxelize)
from src.core.errors import GrabsError


def random_sites(g, batch, size, occupancy=0.3):
    """Active sites (M, 4) [b, x, y, z] of a random batch x size^3 grid."""
    return (torch.rand(batch, size, size, size, generator=g) < occupancy).nonzero()


def to_dense(coords, feats, batch, size):
    """Zero-filled grid (B, C, D, D, D) holding feats (M, C) at coords; differentiable in feats."""
    grid = torch.zeros(batch, size, size, size, feats.shape[1], dtype=feats.dtype)
    grid = grid.index_put(tuple(coords.T), feats)
    return grid.permute(0, 4, 1, 2, 3)


def read_dense(grid, coords):
    """Rows (M, C) of grid (B, C, D, D, D) at coords (M, 4)."""
    return grid.permute(0, 2, 3, 4, 1)[tuple(coords.T)]


def assert_matches_dense(out, ref, params, g):
    """out == ref (float64), and so are the gradients of <out, probe> and <ref, probe> w.r.t. params."""
    torch.testing.assert_close(out, ref, rtol=1e-10, atol=1e-10)
    probe = torch.randn(ref.shape, generator=g, dtype=torch.float64)
    g_out = torch.autograd.grad((out * probe).sum(), params)
    g_ref = torch.autograd.grad((ref * probe).sum(), params)
    for a, b in zip(g_out, g_ref):
        torch.testing.assert_close(a, b, rtol=1e-10, atol=1e-10)


SIZES = [(1, 4, 3), (3, 5, 3), (8, 8, 3), (4, 2, 5), (2, 3, 1), (16, 7, 3)]


@pytest.mark.parametrize("c_in, c_out, k", SIZES)
@pytest.mark.parametrize("bias", [False, True])
def test_submanifold_matches_dense(c_in, c_out, k, bias):
    g = torch.Generator().manual_seed(c_in * 100 + c_out * 10 + k)
    coords = random_sites(g, 2, 7)
    feats = torch.randn(len(coords), c_in, generator=g, dtype=torch.float64, requires_grad=True)
    conv = SubmanifoldConv3d(c_in, c_out, k, bias=bias).double()
    out = conv(SparseTensor(coords, feats)).feats
    w_dense = conv.weight.reshape(k, k, k, c_in, c_out).permute(4, 3, 0, 1, 2)
    ref = read_dense(F.conv3d(to_dense(coords, feats, 2, 7), w_dense, conv.bias, padding=k // 2), coords)
    params = [feats, conv.weight] + ([conv.bias] if bias else [])
    assert_matches_dense(out, ref, params, g)


def test_submanifold_is_translation_invariant_and_reuses_map():
    g = torch.Generator().manual_seed(0)
    coords = random_sites(g, 2, 6)
    feats = torch.randn(len(coords), 3, generator=g)
    conv = SubmanifoldConv3d(3, 4)
    x = SparseTensor(coords, feats)
    shifted = SparseTensor(coords - torch.tensor([0, 5, -9, 2]), feats)
    torch.testing.assert_close(conv(x).feats, conv(shifted).feats)
    y = conv(x)
    assert y.cache is x.cache and x.submanifold_map(3) is x.submanifold_map(3)


@pytest.mark.parametrize("c_in, c_out", [(1, 3), (4, 8), (8, 4), (16, 16)])
@pytest.mark.parametrize("size", [6, 8])
def test_strided_conv_matches_dense(c_in, c_out, size):
    g = torch.Generator().manual_seed(c_in + 7 * c_out + size)
    coords = random_sites(g, 2, size)
    feats = torch.randn(len(coords), c_in, generator=g, dtype=torch.float64, requires_grad=True)
    conv = SparseConv3d(c_in, c_out, bias=True).double()
    y = conv(SparseTensor(coords, feats))
    assert y.stride == 2
    expected = torch.unique(torch.cat([coords[:, :1], coords[:, 1:] // 2], 1), dim=0)
    assert torch.equal(y.coords, expected)  # sorted (b, x, y, z)
    w_dense = conv.weight.reshape(2, 2, 2, c_in, c_out).permute(4, 3, 0, 1, 2)
    dense = F.conv3d(to_dense(coords, feats, 2, size), w_dense, conv.bias, stride=2)
    ref = read_dense(dense, y.coords)
    params = [feats, conv.weight, conv.bias]
    assert_matches_dense(y.feats, ref, params, g)


def test_strided_conv_handles_negative_coordinates():
    g = torch.Generator().manual_seed(3)
    coords = random_sites(g, 2, 8)
    feats = torch.randn(len(coords), 2, generator=g)
    conv = SparseConv3d(2, 3)
    shift = torch.tensor([0, -6, -10, -4])  # even shift: same parent grouping, parents move by shift/2
    a = conv(SparseTensor(coords, feats))
    b = conv(SparseTensor(coords + shift, feats))
    assert torch.equal(b.coords, a.coords + shift // 2)
    torch.testing.assert_close(a.feats, b.feats)


@pytest.mark.parametrize("c_in, c_out", [(1, 3), (4, 8), (8, 4), (16, 16)])
@pytest.mark.parametrize("reuse", [True, False])
def test_transposed_conv_matches_dense(c_in, c_out, reuse):
    g = torch.Generator().manual_seed(c_in + 3 * c_out + int(reuse))
    size = 8
    coords = random_sites(g, 2, size)
    fine = SparseTensor(coords, torch.zeros(len(coords), 1, dtype=torch.float64))
    coarse_coords, _ = fine.downsample_map(2)
    if reuse:  # coarse made by the down conv path: the down map is reused
        coarse_feats = torch.randn(len(coarse_coords), c_in, generator=g, dtype=torch.float64, requires_grad=True)
        coarse = fine.downsample(2, coarse_feats)
    else:      # an unrelated coarse tensor missing some parents: looked up by hash, orphans get 0
        keep = torch.rand(len(coarse_coords), generator=g) < 0.7
        coarse_coords = coarse_coords[keep]
        coarse_feats = torch.randn(len(coarse_coords), c_in, generator=g, dtype=torch.float64, requires_grad=True)
        coarse = SparseTensor(coarse_coords, coarse_feats, stride=2)
    up = SparseConvTranspose3d(c_in, c_out, bias=True).double()
    out = up(coarse, fine)
    assert out.coords is fine.coords and out.stride == 1
    w_dense = up.weight.reshape(2, 2, 2, c_in, c_out).permute(3, 4, 0, 1, 2)
    dense = F.conv_transpose3d(to_dense(coarse_coords, coarse_feats, 2, size // 2), w_dense, up.bias, stride=2)
    ref = read_dense(dense, coords)
    params = [coarse_feats, up.weight, up.bias]
    assert_matches_dense(out.feats, ref, params, g)


def test_conv_rejects_bad_input():
    x = SparseTensor(torch.zeros(1, 4, dtype=torch.int64), torch.zeros(1, 3))
    with pytest.raises(GrabsError, match="input channels"):
        SubmanifoldConv3d(4, 2)(x)
    with pytest.raises(GrabsError, match="odd"):
        SubmanifoldConv3d(3, 2, kernel_size=2)
    with pytest.raises(GrabsError, match="kernel_size == stride"):
        SparseConv3d(3, 2, kernel_size=3, stride=2)
    with pytest.raises(GrabsError, match="stride"):
        SparseConvTranspose3d(3, 2)(x, x)
    with pytest.raises(GrabsError, match=r"\(M, 4\)"):
        SparseTensor(torch.zeros(3, 3, dtype=torch.int64), torch.zeros(3, 1))


def test_lookup_and_keys():
    g = torch.Generator().manual_seed(5)
    coords = random_sites(g, 3, 5) - 2
    x = SparseTensor(coords, torch.zeros(len(coords), 1))
    perm = torch.randperm(len(coords), generator=g)
    assert torch.equal(x.lookup(coords[perm]), perm)
    outside = torch.tensor([[0, 100, 0, 0], [5, 0, 0, 0], [0, -3, -3, -3]])
    assert (x.lookup(outside) == -1).all()
    lo, extent = coords.min(0).values, coords.max(0).values - coords.min(0).values + 1
    assert torch.equal(delinearise(linearise(coords, lo, extent), lo, extent), coords)


# -- voxelize -------------------------------------------------------------------------------------

def test_voxelize_round_trip():
    g = torch.Generator().manual_seed(1)
    a = torch.rand(500, 3, generator=g) * 2 - 1
    b = torch.rand(300, 3, generator=g) * 3
    points, _, offset = collate([a, b])
    assert offset.tolist() == [500, 800]
    batch = batch_index_from_offset(offset)
    coords, p2v = voxelize(points, 0.25, batch)
    assert coords.dtype == torch.int64 and p2v.shape == (800,)
    # every point lies in its voxel, voxels are unique and all used
    torch.testing.assert_close(coords[p2v, 1:], torch.floor(points / 0.25).long(), rtol=0, atol=0)
    assert torch.equal(coords[p2v, 0], batch)
    assert len(torch.unique(coords, dim=0)) == len(coords) == len(torch.unique(p2v))
    assert (coords[:, 1:].min() < 0)  # negative cells handled
    # mean pooling then un-pooling is exact on per-voxel-constant features
    const = torch.randn(len(coords), 5, generator=g)[p2v]
    pooled = voxel_mean(const, p2v, len(coords))
    torch.testing.assert_close(devoxelize(pooled, p2v), const)
    pooled_xyz = voxel_mean(points, p2v, len(coords))
    torch.testing.assert_close(torch.floor(pooled_xyz / 0.25).long(), coords[:, 1:], rtol=0, atol=0)
    parts = split_by_offset(points, offset)
    assert torch.equal(parts[0], a) and torch.equal(parts[1], b)


@pytest.mark.parametrize("bad, message", [
    (torch.zeros(5, 2), r"\(N, 3\)"),
    (torch.zeros(0, 3), "empty"),
    (torch.tensor([[0.0, float("nan"), 0.0]]), "NaN"),
    (torch.tensor([[0.0, float("inf"), 0.0]]), "NaN or inf"),
    (torch.zeros(4, 3, dtype=torch.int64), "float"),
])
def test_voxelize_rejects_bad_points(bad, message):
    with pytest.raises(GrabsError, match=message):
        voxelize(bad, 0.05)
    with pytest.raises(GrabsError, match=message):
        collate([torch.zeros(3, 3), bad])


def test_voxelize_rejects_bad_arguments():
    with pytest.raises(GrabsError, match="voxel_size"):
        voxelize(torch.zeros(3, 3), 0.0)
    with pytest.raises(GrabsError, match="batch_index"):
        voxelize(torch.zeros(3, 3), 0.1, torch.zeros(2, dtype=torch.int64))
    with pytest.raises(GrabsError, match="at least one"):
        collate([])
    with pytest.raises(GrabsError, match="too large"):
        voxelize(torch.tensor([[0.0, 0.0, 0.0], [1e6, 1e6, 1e6]]), 1e-3)
