"""Build the stage-1 networks from the `prior` config section."""
from __future__ import annotations

from priors.diffusion import LatentDiffusion
from priors.encoder import PointEncoder
from priors.orientation import OrientationNet
from priors.shape_prior import ShapePrior
from priors.voxel_encoder import VoxelEncoder


def build_encoder(encoder_cfg) -> PointEncoder:
    """From `prior.encoder` (its `n_points` is the input size the data sampler draws, not a layer's)."""
    c = encoder_cfg
    return PointEncoder([int(n) for n in c.sa_npoints], [float(r) for r in c.sa_radii], [int(k) for k in c.sa_nsample],
                        [int(w) for w in c.sa_widths], int(c.attention_heads), int(c.out_dim))


def build_shape_encoder(encoder_cfg) -> PointEncoder | VoxelEncoder:
    """f_G's encoder: PointNet++ (the paper's, `shape_kind: pointnet2`) or our occupancy CNN (`voxel`)."""
    kind = str(encoder_cfg.shape_kind)
    if kind == "pointnet2":
        return build_encoder(encoder_cfg)
    if kind == "voxel":
        v = encoder_cfg.voxel
        return VoxelEncoder(int(encoder_cfg.out_dim), int(v.resolution), float(v.extent), int(v.width))
    raise ValueError(f"prior.encoder.shape_kind must be pointnet2 or voxel, got {kind!r}")


def build_orientation(prior_cfg) -> OrientationNet:
    return OrientationNet(build_encoder(prior_cfg.encoder), hidden=int(prior_cfg.orientation.hidden))


def build_shape_prior(prior_cfg) -> ShapePrior:
    kind = "ae" if prior_cfg.kind == "ae" else "vae"  # the diffusion variant sits on a VAE
    g = prior_cfg.decoder.grid
    return ShapePrior(build_shape_encoder(prior_cfg.encoder), int(prior_cfg.latent_dim),
                      int(prior_cfg.decoder.width), int(prior_cfg.decoder.n_blocks), kind=kind,
                      fourier_frequencies=int(prior_cfg.decoder.fourier_frequencies),
                      latent_scale=float(prior_cfg.decoder.latent_scale),
                      logvar_init=None if prior_cfg.logvar_init is None else float(prior_cfg.logvar_init),
                      latent_norm=str(prior_cfg.latent_norm),
                      decoder_kind=str(prior_cfg.decoder.kind),
                      grid={"resolution": int(g.resolution), "channels": int(g.channels), "extent": float(g.extent)})


def build_diffusion(prior_cfg) -> LatentDiffusion:
    d = prior_cfg.diffusion
    return LatentDiffusion(build_encoder(prior_cfg.encoder), int(prior_cfg.latent_dim), int(d.denoiser_width),
                           int(d.denoiser_layers), int(d.time_embedding_dim), int(d.timesteps), float(d.beta_start),
                           float(d.beta_end))
