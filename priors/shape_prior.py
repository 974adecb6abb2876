"""Generative prior f_G: point encoder -> latent (VAE or deterministic AE) -> SDF decoder."""
from __future__ import annotations

import torch
from torch import nn

from priors.encoder import PointEncoder
from priors.grid_decoder import GridSDFDecoder
from priors.per_shape_linear import PerShapeLinear
from priors.sdf_decoder import SDFDecoder


class ShapePrior(nn.Module):
    """`kind="vae"`: mu, log sigma^2 and a sampled z (z = mu at eval); `kind="ae"`: z = mu."""

    def __init__(self, encoder: PointEncoder, latent_dim: int, width: int, n_blocks: int, kind: str = "vae",
                 fourier_frequencies: int = 0, latent_scale: float = 1.0, logvar_init: float | None = None,
                 latent_norm: str = "none", decoder_kind: str = "mlp", grid: dict | None = None):
        super().__init__()
        if kind not in ("vae", "ae"):
            raise ValueError(f"ShapePrior kind must be vae or ae, got {kind!r}")
        if latent_norm not in ("none", "batch"):
            raise ValueError(f"ShapePrior latent_norm must be none or batch, got {latent_norm!r}")
        if decoder_kind not in ("mlp", "grid"):
            raise ValueError(f"prior.decoder.kind must be mlp or grid, got {decoder_kind!r}")
        self.kind, self.latent_dim = kind, latent_dim
        self.encoder = encoder
        self.to_latent = PerShapeLinear(encoder.out_dim, 2 * latent_dim if kind == "vae" else latent_dim)
        # "mlp" is the paper's decoder; "grid" our option (priors/grid_decoder.py)
        self.decoder = (SDFDecoder(latent_dim, width, n_blocks, fourier_frequencies, latent_scale) if decoder_kind == "mlp"
                        else GridSDFDecoder(latent_dim, width, n_blocks, fourier_frequencies, latent_scale, **(grid or {})))
        # our option ("none" = the paper): standardise mu over the batch (running statistics at
        # evaluation). Measured here, the pooled encoder feature starts nearly the same for every
        # shape (spread across a batch ~0.001 of its size), so the decoder fits the mean shape and
        # the encoder gets little signal; standardised, the spread is 1 from the first step.
        # BatchNorm makes the loss blind to a common shift of mu, so during training that shift
        # drifts by about Adam's step while the spread is ~1e-3: the running statistics lag the
        # final weights and must be re-measured after training (`calibrate_latent_norm`)
        self.mu_norm = nn.BatchNorm1d(latent_dim, affine=False) if latent_norm == "batch" else None
        if logvar_init is not None and kind == "vae":
            # our option (None = PyTorch's default init, as the paper): start with log sigma^2 =
            # logvar_init for every input, so early samples of z are not pure noise
            with torch.no_grad():
                self.to_latent.weight[latent_dim:].zero_()
                self.to_latent.bias[latent_dim:].fill_(float(logvar_init))

    def encode(self, points: torch.Tensor, valid: torch.Tensor | None = None):
        """points (B, N, 3) canonical and centred -> (mu (B, L), logvar (B, L) or None)."""
        h = self.to_latent(self.encoder(points, valid))
        mu, logvar = (h, None) if self.kind == "ae" else h.chunk(2, dim=-1)
        if self.mu_norm is not None:
            # with running statistics each row is normalised alone: the batch-norm kernel, like a
            # matrix product, rounds by batch size (`priors/per_shape_linear.py`)
            mu = self.mu_norm(mu) if self.training else torch.cat([self.mu_norm(row) for row in mu.split(1)])
        return mu, None if logvar is None else logvar.clamp(-10.0, 10.0)

    @torch.no_grad()
    def calibrate_latent_norm(self, batches) -> int:
        """Re-measure the latent BatchNorm's statistics with the final weights: the plain average
        over `batches` (an iterable of (B, N, 3) canonical centred clouds), then evaluation mode.
        Returns the number of batches used (0 and nothing changed without `latent_norm=batch`)."""
        if self.mu_norm is None:
            return 0
        was_training, momentum = self.training, self.mu_norm.momentum
        self.mu_norm.reset_running_stats()
        self.mu_norm.momentum = None  # cumulative average over the calibration batches
        self.train()
        n = 0
        for points in batches:
            self.encode(points)
            n += 1
        self.mu_norm.momentum = momentum
        self.train(was_training)
        if n == 0:
            raise ValueError("calibrate_latent_norm needs at least one batch")
        return n

    def latent(self, points: torch.Tensor, valid: torch.Tensor | None = None, sample: bool = False) -> torch.Tensor:
        mu, logvar = self.encode(points, valid)
        if sample and logvar is not None:
            return mu + torch.randn_like(mu) * (0.5 * logvar).exp()
        return mu

    def sdf(self, z: torch.Tensor, queries: torch.Tensor) -> torch.Tensor:
        """z (B, L), queries (B, Q, 3) -> (B, Q)."""
        return self.decoder(z, queries)

    def sdf_condition(self, z: torch.Tensor) -> torch.Tensor:
        """z (B, L) -> the decoder's per-shape condition (B, width; the grid decoder's (B, F, R, R, R)),
        for many queries per shape."""
        return self.decoder.condition(z)

    def sdf_from_condition(self, c: torch.Tensor, queries: torch.Tensor) -> torch.Tensor:
        """c from `sdf_condition` ((B, width), or (B, F, R, R, R) for the grid decoder), queries (B, Q, 3) -> (B, Q): the same as `sdf`."""
        return self.decoder.from_condition(c, queries)


def sdf_loss(pred: torch.Tensor, target: torch.Tensor, far_error: float = 0.1, far_weight: float = 0.5,
             balance_sign: bool = False) -> torch.Tensor:
    """L1 on SDF values (B, Q); errors of at least `far_error` count `far_weight` times.

    `balance_sign` (our option, False = the paper): per shape, the queries inside (target < 0) and
    outside weigh half of the loss each. Thin parts (chair legs, rifles, wings) have few inside
    samples; measured on a trained quick prior, the L1 then settles on a small positive SDF over
    the whole part, so marching cubes finds no surface there."""
    err = (pred - target).abs()
    weight = torch.where(err >= far_error, torch.full_like(err, far_weight), torch.ones_like(err))
    if balance_sign:
        inside = (target < 0).to(err.dtype)
        frac_in = inside.mean(-1, keepdim=True)
        has_both = (frac_in > 0) & (frac_in < 1)  # a shape whose queries are all on one side keeps its weights
        sided = torch.where(inside > 0, 0.5 / frac_in.clamp_min(1e-6), 0.5 / (1 - frac_in).clamp_min(1e-6))
        weight = weight * torch.where(has_both, sided, torch.ones_like(sided))
    return (weight * err).mean()


def kl_divergence(mu: torch.Tensor, logvar: torch.Tensor | None) -> torch.Tensor:
    """KL(N(mu, sigma^2) || N(0, I)), averaged over the batch; 0 for a deterministic latent."""
    if logvar is None:
        return mu.new_zeros(())
    return (-0.5 * (1 + logvar - mu.pow(2) - logvar.exp()).sum(-1)).mean()
