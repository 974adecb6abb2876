"""Our f_G training options (issue 3): they default to the paper and do what their docs say."""
import numpy as np
import torch

from priors.build import build_shape_prior
from priors.training_data import PriorBatchSampler
from src.config import load_config
from src.prior_loop import warmup_factor


def test_options_default_to_the_paper():
    p = load_config(["prior=vae"]).prior
    assert p.clutter_warmup == 0 and p.kl_warmup == 0 and p.logvar_init is None
    assert p.decoder.fourier_frequencies == 0 and p.decoder.latent_scale == 1.0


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
