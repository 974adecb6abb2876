import math

import numpy as np
import pytest
import torch

from priors.build import build_diffusion, build_orientation, build_shape_prior
from priors.diffusion import time_embedding
from priors.objectness import ObjectnessJudge
from priors.service import PriorService
from priors.verdict_settings import CHECKS_OFF, VerdictSettings
from priors.orientation import orientation_loss
from src.geometry.chamfer import chamfer_distance
from src.geometry.mesh_extraction import surface_of_volume
from priors.shape_prior import kl_divergence, sdf_loss


def test_shapes(smoke_cfg):
    p = smoke_cfg.prior
    x = torch.rand(3, int(p.encoder.n_points), 3) - 0.5
    f_r, f_g, diff = build_orientation(p), build_shape_prior(p), build_diffusion(p)
    angles = f_r(x)
    assert angles.shape == (3, 3) and angles.abs().max() <= math.pi
    mu, logvar = f_g.encode(x)
    assert mu.shape == logvar.shape == (3, int(p.latent_dim))
    assert f_g.sdf(mu, torch.rand(3, 17, 3)).shape == (3, 17)
    assert diff.sample(x, steps=3).shape == (3, int(p.latent_dim))
    assert diff.loss(mu.detach(), x).ndim == 0
    assert time_embedding(torch.tensor([0.0, 1.0]), 8).shape == (2, 8)


def test_decoder_split_first_layer_is_the_concatenated_layer():
    """The decoder's per-shape condition + per-query part equals its first layer on concat(z, enc(xyz)),
    and gradients still reach every weight (training uses the same path)."""
    from priors.sdf_decoder import SDFDecoder, fourier_features

    torch.manual_seed(0)
    dec = SDFDecoder(latent_dim=8, width=16, n_blocks=2, fourier_frequencies=2, latent_scale=0.1)
    z, q = torch.randn(3, 8), torch.rand(3, 11, 3) - 0.5
    h = dec.inp(torch.cat([0.1 * z.unsqueeze(1).expand(-1, 11, -1), fourier_features(q, 2)], dim=-1))
    reference = dec.out(torch.relu(dec.blocks(h))).squeeze(-1)
    assert torch.allclose(dec.from_condition(dec.condition(z), q), reference, atol=1e-6)
    assert torch.equal(dec(z, q), dec.from_condition(dec.condition(z), q))
    dec(z, q).sum().backward()
    assert all(p.grad is not None and p.grad.abs().sum() > 0 for p in dec.parameters())


def test_ae_is_deterministic(smoke_cfg):
    from src.core.config import load_config

    cfg = load_config(["experiment=smoke", "prior=ae"])
    f_g = build_shape_prior(cfg.prior)
    x = torch.rand(2, 64, 3)
    mu, logvar = f_g.encode(x)
    assert logvar is None and torch.equal(f_g.latent(x, sample=True), mu)
    assert kl_divergence(mu, logvar) == 0 and cfg.prior.kl_weight == 0.0


def test_symmetric_orientation_loss_accepts_a_twins_answer_only():
    """Under `symmetric_loss`, a prediction turned by 180° costs nothing for an object with a 180° twin
    (the observed cloud is the same), and the full loss for an object without one; the equivalent
    targets are exact rotations: R(target_q) == R(target) Rz(q), tilts included."""
    from priors.rotation import euler_to_matrix, matrix_to_euler, rotate
    from priors.symmetry import symmetric_targets

    g = torch.Generator().manual_seed(0)
    target = (torch.rand(2, 3, generator=g) - 0.5) * torch.tensor([6.0, 0.5, 0.5])
    assert torch.allclose(matrix_to_euler(euler_to_matrix(target)), target, atol=1e-5)
    twins = symmetric_targets(target)                                        # (2, 4, 3)
    half = euler_to_matrix(torch.tensor([math.pi, 0.0, 0.0]))                  # yaw pi, no tilt
    assert torch.allclose(euler_to_matrix(twins[:, 2]), euler_to_matrix(target) @ half, atol=1e-5)
    box = torch.tensor([[x, y, z] for x in (-0.4, 0.4) for y in (-0.2, 0.2) for z in (0.0, 0.5)])[None].expand(2, -1, -1)
    gap = torch.cdist(rotate(box, twins[:, 2]), rotate(box, target)).min(-1).values
    assert gap.max() < 1e-5                                                   # a box's 180° twin looks the same
    answer = twins[:, 2]
    sc = torch.stack([answer.sin(), answer.cos()], -1)
    points = rotate(box, target)
    flags = torch.tensor([[True, False, True, False], [True, False, False, False]])   # a box; an object with no twin
    assert orientation_loss(sc[:1], target[:1], points[:1], 0.1, flags[:1]).item() == pytest.approx(0.0, abs=1e-5)
    plain = orientation_loss(sc[1:], target[1:], points[1:], 0.1)
    assert plain.item() > 0.5
    assert orientation_loss(sc[1:], target[1:], points[1:], 0.1, flags[1:]).item() == pytest.approx(plain.item())


def test_losses_are_zero_when_perfect():
    t = torch.rand(4, 10)
    assert sdf_loss(t, t) == 0
    a = torch.rand(2, 3)
    sc = torch.stack([a.sin(), a.cos()], dim=-1)
    assert orientation_loss(sc, a, torch.rand(2, 5, 3)).item() == pytest.approx(0.0, abs=1e-6)
    # wrapped: -179° vs 179° is a 2° error, not 358° (plus the small (sin, cos) distance)
    p, t = torch.tensor([[math.radians(179), 0, 0]]), torch.tensor([[math.radians(-179), 0, 0]])
    err = orientation_loss(torch.stack([p.sin(), p.cos()], -1), t)
    chord2 = (2 * math.sin(math.radians(1))) ** 2
    assert err.item() == pytest.approx(math.radians(2) / 3 + chord2 / 3, abs=1e-5)
    assert kl_divergence(torch.zeros(2, 4), torch.zeros(2, 4)) == 0
    # far errors count half
    assert sdf_loss(torch.tensor([0.2]), torch.tensor([0.0])).item() == pytest.approx(0.1)


def test_balanced_sign_loss_weighs_inside_and_outside_equally():
    """One inside query among four: balanced, its error weighs as much as the three outside ones."""
    target = torch.tensor([[-0.01, 0.02, 0.03, 0.04]])
    inside_err = target + torch.tensor([[0.02, 0.0, 0.0, 0.0]])    # only the inside query is off by 0.02
    outside_err = target + torch.tensor([[0.0, 0.02, 0.02, 0.02]])  # the three outside ones are
    assert sdf_loss(inside_err, target).item() == pytest.approx(0.005)
    assert sdf_loss(inside_err, target, balance_sign=True).item() == pytest.approx(0.5 / 0.25 * 0.02 / 4)
    assert sdf_loss(inside_err, target, balance_sign=True).item() == pytest.approx(
        sdf_loss(outside_err, target, balance_sign=True).item())
    all_out = torch.tensor([[0.01, 0.02]])  # one side only: the plain loss
    assert sdf_loss(all_out + 0.01, all_out, balance_sign=True).item() == pytest.approx(0.01)


class SpherePrior(torch.nn.Module):
    """A stand-in prior whose every latent decodes to a sphere of radius 0.3."""

    def latent(self, points, valid=None, sample=False):
        return torch.zeros(points.shape[0], 1)

    def sdf(self, z, queries):
        return queries.norm(dim=-1) - 0.3


class IdentityOrientation(torch.nn.Module):
    def forward(self, points, valid=None):
        return torch.zeros(points.shape[0], 3)


def test_reconstruction_grid_is_exact():
    def service(resolution, **kw):
        settings = VerdictSettings(sdf_threshold=0.02, chamfer_threshold=0.05, reweight_rounds=True, min_candidate_points=50,
                                   grid_resolution=resolution, grid_extent=1.0, n_surface_samples=4096, ddim_steps=20,
                                   input_scale=1.0, **CHECKS_OFF)
        return PriorService(IdentityOrientation(), SpherePrior(), settings, **kw)

    vol = service(9, coarse_to_fine=False).volumes(torch.zeros(1, 1))[0]
    axis = np.linspace(-1, 1, 9)
    assert vol[4, 4, 4] == pytest.approx(-0.3) and vol[8, 4, 4] == pytest.approx(axis[8] - 0.3)
    assert vol[2, 6, 4] == pytest.approx(math.hypot(axis[2], axis[6]) - 0.3, abs=1e-6)
    # the surface as the prior evaluation takes it: the service's volume, then marching cubes
    surface = surface_of_volume(service(33).volumes(torch.zeros(1, 1))[0], 1.0, 2000)
    assert np.abs(np.linalg.norm(surface, axis=1) - 0.3).max() < 0.01


def test_objectness_accepts_the_shape_and_rejects_others():
    settings = VerdictSettings(sdf_threshold=0.02, chamfer_threshold=0.05, reweight_rounds=True, min_candidate_points=50,
                               grid_resolution=33, grid_extent=1.0, n_surface_samples=2000, ddim_steps=20, input_scale=1.0,
                               **CHECKS_OFF)
    judge = ObjectnessJudge(IdentityOrientation(), SpherePrior(), settings)
    rng = np.random.default_rng(0)
    d = rng.normal(size=(800, 3))
    sphere = 0.3 * d / np.linalg.norm(d, axis=1, keepdims=True) + [2.0, 1.0, 0.0]  # anywhere in the scene
    v = judge(sphere)
    assert v.positive and v.mask.all() and v.chamfer < 0.02 and v.score == pytest.approx(10 - v.chamfer)
    plane = np.stack([rng.uniform(-0.5, 0.5, 800), rng.uniform(-0.5, 0.5, 800), np.zeros(800)], 1)
    assert not judge(plane).positive
    half = sphere[sphere[:, 0] > 2.0]  # a hemisphere: the full sphere is far from it
    assert not judge(half).positive


def test_chamfer_distance():
    a = np.zeros((1, 3))
    b = np.array([[1.0, 0, 0], [0, 2.0, 0]])
    assert chamfer_distance(a, b) == pytest.approx(0.5 * (1.0 + 1.5))


def test_orientation_net_can_fit_a_batch(smoke_cfg):
    """The loss gives a usable signal: f_R memorises the yaw of a fixed batch of rotated objects."""
    from priors.rotation import random_angles, rotate, wrap_angle
    from src.data.object_store import ObjectKey, make_shape

    torch.manual_seed(0)
    f_r = build_orientation(smoke_cfg.prior)
    rng = np.random.default_rng(0)
    clouds = [make_shape(0, ObjectKey("chair", "train", i)).sample_surface(128, rng)[0] for i in range(8)]
    canonical = torch.tensor(np.stack(clouds), dtype=torch.float32)
    angles = random_angles(8, torch.Generator().manual_seed(0), 0.0)
    observed = rotate(canonical - canonical.mean(1, keepdim=True), angles)
    opt = torch.optim.Adam(f_r.parameters(), lr=3e-3)
    for _ in range(400):
        loss = orientation_loss(f_r.sin_cos(observed), angles, l1_weight=0.1)
        opt.zero_grad()
        loss.backward()
        opt.step()
    err = wrap_angle(f_r(observed)[:, 0] - angles[:, 0]).abs().rad2deg()
    assert err.median() < 10.0
