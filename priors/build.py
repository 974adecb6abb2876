"""Build the stage-1 networks from the `prior` config section."""
from __future__ import annotations

from priors.diffusion import LatentDiffusion
from priors.encoder import PointEncoder
from priors.orientation import OrientationNet
from priors.shape_prior import ShapePrior


def build_orientation(prior_cfg) -> OrientationNet:
    return OrientationNet(PointEncoder.from_config(prior_cfg.encoder), hidden=int(prior_cfg.orientation.hidden))


def build_shape_prior(prior_cfg) -> ShapePrior:
    kind = "ae" if prior_cfg.kind == "ae" else "vae"  # the diffusion variant sits on a VAE
    return ShapePrior(PointEncoder.from_config(prior_cfg.encoder), int(prior_cfg.latent_dim),
                      int(prior_cfg.decoder.width), int(prior_cfg.decoder.n_blocks), kind=kind,
                      fourier_frequencies=int(prior_cfg.decoder.fourier_frequencies),
                      latent_scale=float(prior_cfg.decoder.latent_scale),
                      logvar_init=None if prior_cfg.get("logvar_init") is None else float(prior_cfg.logvar_init),
                      latent_norm=str(prior_cfg.get("latent_norm", "none")))


def build_diffusion(prior_cfg) -> LatentDiffusion:
    d = prior_cfg.diffusion
    return LatentDiffusion(PointEncoder.from_config(prior_cfg.encoder), int(prior_cfg.latent_dim), int(d.denoiser_width),
                           int(d.denoiser_layers), int(d.time_embedding_dim), int(d.timesteps), float(d.beta_start),
                           float(d.beta_end))
