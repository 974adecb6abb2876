"""f_G's occupancy-CNN encoder option (`prior.encoder.shape_kind=voxel`): off in the paper's config,
occupancy of the valid points only, batch-independent at evaluation, trainable into a bundle."""
import numpy as np
import pytest
import torch

from priors.build import build_orientation, build_shape_prior
from priors.verdict_settings import VerdictSettings
from priors.encoder import PointEncoder
from priors.bundle import load_prior_bundle
from priors.grid_decoder import GridSDFDecoder
from priors.objectness import ObjectnessJudge
from priors.voxel_encoder import VoxelEncoder
from src.core.config import load_config
from src.core.errors import GrabsError
from src.stages.prior import train_prior


def test_the_paper_keeps_pointnet2_and_f_r_always_does():
    assert isinstance(build_shape_prior(load_config(["experiment=paper"]).prior).encoder, PointEncoder)
    p = load_config(["experiment=smoke", "prior.encoder.shape_kind=voxel", "prior.encoder.voxel.resolution=16"]).prior
    assert isinstance(build_shape_prior(p).encoder, VoxelEncoder)
    assert isinstance(build_orientation(p).encoder, PointEncoder)


@pytest.mark.parametrize("overrides,error", [(["prior.encoder.shape_kind=voxels"], ValueError),
                                             (["prior.encoder.shape_kind=voxel", "prior.encoder.voxel.resolution=24"], GrabsError)])   # refused as the config is read
def test_bad_encoder_settings_are_named(overrides, error):
    with pytest.raises(error, match="prior.encoder"):
        build_shape_prior(load_config(["experiment=smoke", *overrides]).prior)


def test_occupancy_marks_the_cells_of_valid_points_only():
    enc = VoxelEncoder(8, resolution=8, extent=1.0)
    xyz = torch.tensor([[[-0.99, -0.99, -0.99], [0.9, 0.1, -0.3], [5.0, 0.0, 0.0], [0.0, 0.0, 0.0]]])
    valid = torch.tensor([[True, True, True, False]])
    occ = enc.occupancy(xyz, valid)[0, 0]
    assert occ.sum() == 3
    assert occ[0, 0, 0] == 1 and occ[7, 4, 2] == 1 and occ[7, 4, 4] == 1  # the far point: the border cell
    assert occ[4, 4, 4] == 0                                               # padding leaves no mark


@torch.no_grad()
def test_each_shape_gets_its_batch_of_one_bits_and_shapes_differ():
    torch.manual_seed(0)
    enc = VoxelEncoder(32, resolution=16).eval()
    xyz = torch.rand(7, 300, 3) - 0.5
    xyz[3] *= 0.3                                                          # a smaller shape
    out = enc(xyz)
    for i in (0, 3, 6):
        assert torch.equal(out[i:i + 1], enc(xyz[i:i + 1]))
    assert (out[3] - out[0]).abs().max() > 1e-3


def test_smoke_training_with_both_options_gives_a_bundle_that_scores(tmp_path):
    cfg = load_config(["experiment=smoke", "prior=ae", "prior.encoder.shape_kind=voxel", "prior.encoder.voxel.resolution=16",
                       "prior.decoder.kind=grid", "prior.decoder.grid.resolution=8",
                       f"data.cache_dir={tmp_path / 'cache'}", f"run.root={tmp_path}", "run.name=r"])
    train_prior(cfg, tmp_path / "r")
    bundle = load_prior_bundle(tmp_path / "r")
    f_g = bundle["shape_prior"]
    assert isinstance(f_g.encoder, VoxelEncoder) and isinstance(f_g.decoder, GridSDFDecoder)
    points = np.random.default_rng(0).uniform(-0.4, 0.4, (128, 3))
    z = f_g.latent(torch.from_numpy(points[None]).float())
    assert z.shape == (1, 16) and torch.isfinite(z).all()
    verdict = ObjectnessJudge(bundle["orientation"], f_g, VerdictSettings.from_bundle(bundle))(points)
    assert verdict.mask.shape == (128,) and isinstance(verdict.positive, bool)
