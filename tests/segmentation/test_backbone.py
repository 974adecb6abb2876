"""The sparse U-Net on synthetic room-sized clouds: shapes, gradients, determinism, config."""
import math

import pytest
import torch

from segmentation.backbone import SparseUNet
from segmentation.scene_frame import scene_relative_features
from segmentation.build import build_backbone
from segmentation.voxelize import batch_index_from_offset, collate, voxelize
from src.core.errors import GrabsError

QUICK = [16, 32, 64, 64]


def room_cloud(n, seed, size=(6.0, 5.0, 2.0), n_objects=5):
    """Surface-like room (n, 3): floor, four walls and a few boxes, sampled by area."""
    g = torch.Generator().manual_seed(seed)
    sx, sy, sz = size
    rects = [((0, 0, 0), (sx, 0, 0), (0, sy, 0)), ((0, 0, 0), (sx, 0, 0), (0, 0, sz)),
             ((0, sy, 0), (sx, 0, 0), (0, 0, sz)), ((0, 0, 0), (0, sy, 0), (0, 0, sz)),
             ((sx, 0, 0), (0, sy, 0), (0, 0, sz))]
    for _ in range(n_objects):
        x0, y0 = (torch.rand(2, generator=g) * torch.tensor([sx - 1.5, sy - 1.5]) + 0.5).tolist()
        w, d, h = (torch.rand(3, generator=g) * 0.6 + 0.3).tolist()
        rects += [((x0, y0, h), (w, 0, 0), (0, d, 0)), ((x0, y0, 0), (w, 0, 0), (0, 0, h)),
                  ((x0, y0 + d, 0), (w, 0, 0), (0, 0, h)), ((x0, y0, 0), (0, d, 0), (0, 0, h)),
                  ((x0 + w, y0, 0), (0, d, 0), (0, 0, h))]
    o, u, v = (torch.tensor([r[i] for r in rects], dtype=torch.float32) for i in range(3))
    area = torch.linalg.cross(u, v).norm(dim=1)
    which = torch.multinomial(area, n, replacement=True, generator=g)
    s, t = torch.rand(2, n, 1, generator=g)
    pts = o[which] + s * u[which] + t * v[which]
    return pts + 0.005 * torch.randn(pts.shape, generator=g)


@pytest.fixture(scope="module")
def room():
    return room_cloud(20000, seed=0)


def test_room_is_realistic(room):
    coords, _ = voxelize(room, 0.05)
    assert 8000 < len(coords) < 20000


def test_forward_backward_on_room(room):
    torch.manual_seed(0)
    net = SparseUNet(4, QUICK, 32)
    (out,) = net([room])
    assert out.shape == (20000, 32) and torch.isfinite(out).all()
    probe = torch.randn(out.shape, generator=torch.Generator().manual_seed(1))
    (out * probe).sum().backward()
    for name, p in net.named_parameters():
        assert p.grad is not None and torch.isfinite(p.grad).all(), name
        assert p.grad.abs().sum() > 0, name


def test_same_seed_same_output(room):
    small = room[:5000]
    outs = []
    for _ in range(2):
        torch.manual_seed(3)
        net = SparseUNet(4, [8, 16, 16], 8, blocks_per_level=2)
        outs.append(net([small])[0])
    assert torch.equal(outs[0], outs[1])


def test_same_seed_same_gradients_under_seed_everything(room):
    """The threaded index_add_ behind the gathers' backward sums in a varying order; with torch's
    deterministic algorithms (seed_everything, `run.deterministic`) two backward passes agree."""
    from src.core.seeding import seed_everything

    was = torch.are_deterministic_algorithms_enabled()
    try:
        seed_everything(0)
        net = SparseUNet(4, QUICK, 32)
        probe = torch.randn(len(room), 32, generator=torch.Generator().manual_seed(1))
        grads = []
        for _ in range(3):
            net.zero_grad()
            (net([room])[0] * probe).sum().backward()
            grads.append([p.grad.clone() for p in net.parameters()])
        assert all(torch.equal(a, b) for g in grads[1:] for a, b in zip(grads[0], g))
    finally:
        torch.use_deterministic_algorithms(was)


@pytest.mark.parametrize("norm", ["layer", "batch"])
def test_batched_scenes_match_single(norm):
    """Scenes never mix: convs stay inside a batch index, and LayerNorm has no batch statistics."""
    a, b = room_cloud(3000, 1), room_cloud(2000, 2, size=(4.0, 3.0, 2.5)) + 10.0
    torch.manual_seed(0)
    net = SparseUNet(4, [8, 16, 16], 8, norm=norm).eval()  # BatchNorm only matches in eval()
    both = net([a, b])
    assert [x.shape for x in both] == [(3000, 8), (2000, 8)]
    torch.testing.assert_close(both[0], net([a])[0])
    torch.testing.assert_close(both[1], net([b])[0])


def test_backbone_output_levels():
    pts = room_cloud(4000, 4)
    net = SparseUNet(4, [8, 16, 24], 12)
    xyz, _, offset = collate([pts, pts[:1500] + 1.0])
    out = net.forward_batched(xyz, offset)
    assert out.point_feats.shape == (5500, 12)
    assert [lv.feats.shape[1] for lv in out.levels] == [24, 16, 8]
    assert [lv.stride for lv in out.levels] == [4, 2, 1]
    batch = batch_index_from_offset(offset)
    for lv, p2l in zip(out.levels, out.point_to_level):
        cell = torch.floor(xyz / (0.05 * lv.stride)).long()
        assert torch.equal(lv.coords[p2l, 1:], cell) and torch.equal(lv.coords[p2l, 0], batch)
    torch.testing.assert_close(out.voxels.feats[out.point_to_voxel], out.point_feats)


def test_scene_relative_features():
    pts = torch.tensor([[0.0, 0.0, 1.0], [2.0, 4.0, 3.0], [10.0, 10.0, 10.0], [12.0, 10.0, 11.0]])
    f = scene_relative_features(pts, torch.tensor([0, 0, 1, 1]), 2)
    expected = torch.tensor([[-1.0, -2.0, 0.0, 1.0], [1.0, 2.0, 2.0, 1.0],
                             [-1.0, 0.0, 0.0, 1.0], [1.0, 0.0, 1.0, 1.0]])
    torch.testing.assert_close(f, expected)


def test_custom_features_and_bad_input():
    pts = room_cloud(1000, 5)
    net = SparseUNet(6, [8, 8], 4)
    (out,) = net([pts], [torch.randn(1000, 6)])
    assert out.shape == (1000, 4)
    with pytest.raises(GrabsError, match=r"features \(1000, 6\)"):
        net([pts])  # default features have 4 channels
    bad = pts.clone()
    bad[3, 1] = math.nan
    with pytest.raises(GrabsError, match="NaN"):
        SparseUNet(4, [8], 4)([bad])
    with pytest.raises(GrabsError, match="widths"):
        SparseUNet(4, [], 4)
    with pytest.raises(GrabsError, match="norm"):
        SparseUNet(4, [8], 4, norm="group")


def test_from_config():
    from src.core.config import load_config

    cfg = load_config([]).seg.backbone
    net = build_backbone(cfg, in_dim=4)
    assert net.widths == [32, 64, 128, 256, 256] and net.out_dim == 128 and net.voxel_size == 0.05
    with pytest.raises(GrabsError, match="widths is missing"):
        build_backbone({"voxel_size": 0.05, "out_dim": 8}, 4)


def test_learns_a_per_point_label():
    """A few AdamW steps fit floor / wall / object labels of one small room."""
    pts = room_cloud(3000, 6)
    wall = (pts[:, 0] < 0.02) | (pts[:, 0] > 5.98) | (pts[:, 1] < 0.02) | (pts[:, 1] > 4.98)
    label = torch.where(pts[:, 2] < 0.02, 0, torch.where(wall, 1, 2))
    torch.manual_seed(0)
    net = SparseUNet(4, [8, 16, 16], 3)
    opt = torch.optim.AdamW(net.parameters(), 3e-3)
    losses = []
    for _ in range(25):
        loss = torch.nn.functional.cross_entropy(net([pts])[0], label)
        opt.zero_grad()
        loss.backward()
        opt.step()
        losses.append(loss.item())
    assert losses[-1] < 0.5 * losses[0]
