"""Our f_G training options (issue 3): they default to the paper and do what their docs say."""
import numpy as np
import torch

from priors.build import build_shape_prior
from priors.training_data import PriorBatchSampler
from src.data.clutter import cylinder_crop_on_floor, mixture_cloud
from src.core.config import load_config
from src.stages.prior_recipes import warmup_factor


def test_options_default_to_the_paper():
    p = load_config(["prior=vae"]).prior
    assert p.clutter_warmup == 0 and p.kl_warmup == 0 and p.logvar_init is None
    assert p.decoder.fourier_frequencies == 0 and p.decoder.latent_scale == 1.0 and p.latent_norm == "none"
    assert build_shape_prior(p).mu_norm is None  # the paper's network: no extra parameters or buffers


def test_warmup_factor_holds_then_ramps():
    assert warmup_factor(0, 0) == warmup_factor(10**6, 0) == 1.0
    assert warmup_factor(0, 100) == 0.0 and warmup_factor(25, 100) == 0.0
    assert abs(warmup_factor(50, 100) - 1 / 3) < 1e-9
    assert warmup_factor(100, 100) == 1.0 and warmup_factor(500, 100) == 1.0


def test_logvar_init_sets_the_initial_posterior_width():
    p = load_config(["experiment=smoke", "prior=vae", "prior.logvar_init=-9"]).prior
    _, logvar = build_shape_prior(p).encode(torch.rand(3, int(p.encoder.n_points), 3) - 0.5)
    assert torch.allclose(logvar, torch.full_like(logvar, -9.0))
    _, default = build_shape_prior(load_config(["experiment=smoke", "prior=vae"]).prior).encode(torch.rand(3, 64, 3))
    assert default.abs().max() < 2.0  # PyTorch's init: sigma ~ 1


def test_clutter_strength_zero_gives_clean_inputs(tmp_path):
    cfg = load_config(["experiment=smoke", f"data.cache_dir={tmp_path}"])
    sampler = PriorBatchSampler(cfg.data, cfg.prior, 0, "train", cfg.data.cache_dir)
    sampler.clutter_strength = 0.0
    for seed in range(5):
        _, is_object = sampler.input_cloud(sampler.keys[0], np.random.default_rng(seed))
        assert is_object.all()
    sampler.clutter_strength = 1.0
    assert sampler.clutter_config() is cfg.data.objects.clutter


def test_batch_latent_norm_standardises_mu_in_training_and_is_fixed_at_evaluation():
    for kind in ("vae", "ae"):
        p = load_config(["experiment=smoke", f"prior={kind}", "prior.latent_norm=batch"]).prior
        torch.manual_seed(0)
        prior = build_shape_prior(p).train()
        clouds = torch.rand(8, int(p.encoder.n_points), 3) - 0.5
        mu, _ = prior.encode(clouds)
        raw = prior.to_latent(prior.encoder(clouds))[:, :mu.shape[1]]
        # over the batch every latent dimension has mean 0 and a variance near 1 (BatchNorm's eps
        # shrinks it where the raw spread is as small as an untrained encoder's), far above the raw one
        assert torch.allclose(mu.mean(0), torch.zeros(mu.shape[1]), atol=1e-5)
        var = mu.var(0, unbiased=False)
        assert (var > 0.5).all() and (var <= 1.0 + 1e-4).all()
        assert (var > 100 * raw.var(0, unbiased=False)).all()
        prior.eval()
        one, _ = prior.encode(clouds[:1])
        both, _ = prior.encode(clouds[:2])
        assert torch.allclose(one[0], both[0], atol=1e-5)  # running statistics: a set's z does not depend on its batch


def test_unknown_latent_norm_is_refused():
    import pytest
    p = load_config(["experiment=smoke", "prior=vae", "prior.latent_norm=layer"]).prior
    with pytest.raises(ValueError, match="latent_norm"):
        build_shape_prior(p)


def test_calibration_replaces_stale_latent_statistics_with_those_of_the_final_weights():
    p = load_config(["experiment=smoke", "prior=vae", "prior.latent_norm=batch"]).prior
    torch.manual_seed(0)
    prior = build_shape_prior(p).eval()
    clouds = torch.rand(16, int(p.encoder.n_points), 3) - 0.5
    with torch.no_grad():
        prior.mu_norm.running_mean.fill_(5.0)  # stale: what training's lagging average can leave
        stale, _ = prior.encode(clouds)
        prior.train()
        fresh, _ = prior.encode(clouds)       # batch statistics of the final weights
        prior.eval()
    assert not torch.allclose(stale, fresh, atol=1e-2)
    assert prior.calibrate_latent_norm([clouds]) == 1 and not prior.training
    with torch.no_grad():
        calibrated, _ = prior.encode(clouds)
    # one calibration batch: evaluation now standardises as training did on it (BatchNorm keeps the
    # unbiased variance, so values differ by up to sqrt(16/15) - 1 = 3%)
    assert (calibrated - fresh).abs().max() < 0.04 * fresh.abs().max()
    assert (stale - fresh).abs().max() > 1.0
    assert build_shape_prior(load_config(["experiment=smoke", "prior=vae"]).prior).calibrate_latent_norm([clouds]) == 0


def test_training_calibrates_the_latent_norm(tmp_path):
    from src.stages.prior import PriorTrainer

    cfg = load_config(["experiment=smoke", "prior=ae", "prior.latent_norm=batch", "prior.latent_norm_batches=3",
                       f"data.cache_dir={tmp_path / 'cache'}", f"run.root={tmp_path}", "run.name=r"])
    trainer = PriorTrainer(cfg, tmp_path / "r")
    trainer.train_stage("orientation")
    result = trainer.train_stage("generative")
    assert result["latent_norm_batches"] == 3
    assert int(trainer.shape_prior.mu_norm.num_batches_tracked) == 3 and not trainer.shape_prior.training


def test_negatives_are_structure_only_with_an_empty_target(tmp_path):
    """prior.negatives.p: f_G batches hold floor/wall-only clouds whose every SDF target is
    +empty_sdf; f_R batches never do, and p = 0 draws nothing (the paper's stream is unchanged)."""
    base = ["experiment=smoke", f"data.cache_dir={tmp_path}"]
    cfg = load_config(base + ["prior.negatives.p=1.0", "prior.negatives.empty_sdf=0.1"])
    sampler = PriorBatchSampler(cfg.data, cfg.prior, 0, "train", cfg.data.cache_dir)
    b = sampler.batch(4, np.random.default_rng(0), torch.Generator().manual_seed(0))
    assert torch.all(b["sdf"] == 0.1) and not b["is_object"].any()
    heights = b["canonical"][..., 2].amax(1) - b["canonical"][..., 2].amin(1)
    assert (heights <= cfg.prior.negatives.wall_height + 0.05).all()
    orientation = sampler.batch(4, np.random.default_rng(0), torch.Generator().manual_seed(0), with_sdf=False)
    assert orientation["is_object"].any()  # f_R trains on objects only
    off = load_config(base)
    assert off.prior.negatives.p == 0.0
    paper = PriorBatchSampler(off.data, off.prior, 0, "train", off.data.cache_dir)
    zero = PriorBatchSampler(off.data, load_config(base + ["prior.negatives.p=0.0"]).prior, 0, "train", off.data.cache_dir)
    a = paper.batch(3, np.random.default_rng(1), torch.Generator().manual_seed(1))
    c = zero.batch(3, np.random.default_rng(1), torch.Generator().manual_seed(1))
    assert torch.equal(a["observed"], c["observed"]) and torch.equal(a["sdf"], c["sdf"])


def test_partial_negatives_are_cut_objects_with_an_empty_target(tmp_path):
    """prior.negatives.partial: f_G samples that keep one side of a vertical cut through an object
    (a fraction U(keep) of its points) with the no-surface target; f_R batches never hold them."""
    clean = ["data.objects.clutter.p_fragments=0", "data.objects.clutter.p_plane=0",
             "data.objects.clutter.p_holes=0", "data.objects.clutter.noise_std=0"]
    cfg = load_config(["experiment=smoke", f"data.cache_dir={tmp_path}", *clean, "prior.negatives.empty_sdf=0.1",
                       "prior.negatives.partial.p=1.0", "prior.negatives.partial.keep=[0.3,0.3]"])
    sampler = PriorBatchSampler(cfg.data, cfg.prior, 0, "train", cfg.data.cache_dir)
    b = sampler.batch(4, np.random.default_rng(0), torch.Generator().manual_seed(0))
    assert torch.all(b["sdf"] == 0.1) and not b["is_object"].any()
    n = b["canonical"].shape[1]
    for cloud in b["canonical"]:
        distinct = len(torch.unique(cloud, dim=0))
        assert 0.2 * n < distinct <= 0.3 * n + 1     # resampled from the 30% on one side of the plane
    whole = sampler.batch(4, np.random.default_rng(0), torch.Generator().manual_seed(0), with_sdf=False)
    assert whole["is_object"].all()                    # f_R trains on whole objects only
    assert len(torch.unique(whole["canonical"][0], dim=0)) == n


def test_mixture_negatives_are_pieces_of_several_objects_with_an_empty_target(tmp_path):
    """prior.negatives.mixture: f_G samples made of pieces of 2-3 objects side by side on one floor,
    wider than one object, with the no-surface target; a max_share that cannot hold 2 pieces errs."""
    import pytest

    from src.core.errors import GrabsError

    base = ["experiment=smoke", f"data.cache_dir={tmp_path}", "prior.negatives.empty_sdf=0.1"]
    cfg = load_config(base + ["prior.negatives.mixture.p=1.0"])
    sampler = PriorBatchSampler(cfg.data, cfg.prior, 0, "train", cfg.data.cache_dir)
    b = sampler.batch(6, np.random.default_rng(0), torch.Generator().manual_seed(0))
    assert torch.all(b["sdf"] == 0.1) and not b["is_object"].any()
    surfaces = [sampler.samples(key).surface for key in sampler.keys[:3]]
    for k in (2, 3):
        cloud, piece = mixture_cloud(surfaces[:k], np.random.default_rng(k), 600, 0.6, (0.6, 1.0), 0.0)
        assert cloud.shape == (600, 3) and np.bincount(piece, minlength=k).max() <= 0.6 * 600
        assert len(np.unique(piece)) == k
        floors = [cloud[piece == i, 2].min() for i in range(k)]
        assert min(floors) >= 0.0 and max(floors) < 0.05                  # all stand on one floor
        centres = np.stack([cloud[piece == i, :2].mean(0) for i in range(k)])
        assert np.linalg.norm(centres[1:] - centres[:-1], axis=1).min() > 0.1   # side by side, not stacked
    bad = load_config(base + ["prior.negatives.mixture.p=1.0", "prior.negatives.mixture.max_share=0.5"])
    with pytest.raises(GrabsError, match="max_share"):
        PriorBatchSampler(bad.data, bad.prior, 0, "train", bad.data.cache_dir).batch(
            2, np.random.default_rng(0), torch.Generator().manual_seed(0))


def test_on_floor_negatives_are_part_of_an_object_in_a_cylinder_with_floor(tmp_path):
    """prior.negatives.on_floor: f_G samples of an object's points inside a vertical cylinder (a share
    U(keep) of the object) and U(floor_share) floor points over the cylinder's disc, with the
    no-surface target; bad ranges are a one-line error."""
    import pytest

    from src.core.errors import GrabsError

    base = ["experiment=smoke", f"data.cache_dir={tmp_path}", "prior.negatives.empty_sdf=0.1"]
    cfg = load_config(base + ["prior.negatives.on_floor.p=1.0"])
    sampler = PriorBatchSampler(cfg.data, cfg.prior, 0, "train", cfg.data.cache_dir)
    b = sampler.batch(4, np.random.default_rng(0), torch.Generator().manual_seed(0))
    assert torch.all(b["sdf"] == 0.1) and not b["is_object"].any()
    rng = np.random.default_rng(1)
    surface = rng.normal(size=(4000, 3))
    surface = (surface / np.linalg.norm(surface, axis=1, keepdims=True) * 0.5 + [0.2, -0.1, 0.5]).astype(np.float32)
    for seed in range(5):
        cloud = cylinder_crop_on_floor(surface, np.random.default_rng(seed), 500, (0.3, 0.4), (0.5, 0.5), (0.4, 0.4), 0.0)
        floor = cloud[:, 2] == surface[:, 2].min()
        assert cloud.shape == (500, 3) and floor.sum() == 200          # 40% floor, at the object's base
        xy = cloud[:, :2]
        assert np.linalg.norm(xy - xy[floor].mean(0), axis=1).max() < 0.5 + 0.1   # all inside the cylinder
        assert {tuple(p) for p in cloud[~floor]} <= {tuple(p) for p in surface}   # the rest: object points
        kept = (np.linalg.norm(surface[:, :2] - xy[floor].mean(0), axis=1) < 0.5).mean()
        assert 0.2 < kept < 0.5                                          # the cylinder holds U(0.3, 0.4) of it
    walls = [cylinder_crop_on_floor(surface, np.random.default_rng(seed), 500, (0.9, 1.0), (0.7, 0.7), (0.5, 0.5), 0.0,
                                    p_wall=1.0, wall_height=1.2) for seed in range(5)]
    tall = [(c[:, 2] > surface[:, 2].max() + 1e-6).sum() for c in walls]
    assert max(tall) > 0                   # a wall behind the object rises above it (1.2 > the ball's 1.0)
    assert all(np.isclose(c[:, 2], surface[:, 2].min()).sum() + t <= 250 for c, t in zip(walls, tall))   # structure: 50%
    bad = load_config(base + ["prior.negatives.on_floor.p=1.0", "prior.negatives.on_floor.floor_share=[0.5,1.0]"])
    with pytest.raises(GrabsError, match="on_floor"):
        PriorBatchSampler(bad.data, bad.prior, 0, "train", bad.data.cache_dir).batch(
            2, np.random.default_rng(0), torch.Generator().manual_seed(0))


def test_init_from_starts_from_a_bundle_and_rejects_other_networks(tmp_path):
    import pytest

    from src.core.errors import GrabsError
    from src.stages.prior import PriorTrainer, train_prior

    base = ["experiment=smoke", f"data.cache_dir={tmp_path / 'cache'}", f"run.root={tmp_path}"]
    train_prior(load_config(base + ["run.name=a"]), tmp_path / "a")
    bundle = tmp_path / "a" / "checkpoints" / "prior.pt"
    start = PriorTrainer(load_config(base + ["run.name=b", f"prior.init_from={bundle}"]), tmp_path / "b")
    saved = torch.load(bundle, weights_only=True)["shape_prior"]
    assert all(torch.equal(v, start.shape_prior.state_dict()[k]) for k, v in saved.items())
    with pytest.raises(GrabsError, match="shape"):
        PriorTrainer(load_config(base + ["run.name=c", f"prior.init_from={bundle}", "prior.decoder.width=48"]), tmp_path / "c")
    # only f_R from the bundle: f_G keeps its seeded initialisation, whatever its shape
    fr_only = PriorTrainer(load_config(base + ["run.name=d", f"prior.init_from={bundle}", "prior.init_networks=[orientation]",
                                               "prior.decoder.width=48"]), tmp_path / "d")
    saved_fr = torch.load(bundle, weights_only=True)["orientation"]
    assert all(torch.equal(v, fr_only.orientation.state_dict()[k]) for k, v in saved_fr.items())
    fresh = PriorTrainer(load_config(base + ["run.name=e", "prior.decoder.width=48"]), tmp_path / "e")
    assert all(torch.equal(v, fresh.shape_prior.state_dict()[k]) for k, v in fr_only.shape_prior.state_dict().items())
    with pytest.raises(GrabsError, match="init_networks"):
        PriorTrainer(load_config(base + ["run.name=f", f"prior.init_from={bundle}", "prior.init_networks=[decoder]"]), tmp_path / "f")
