"""Latent diffusion in the VAE's latent space, conditioned on an encoding of the input shape.

Linear beta schedule (1e-4 -> 0.02, T = 1000), the denoiser predicts x0 from
concat(noisy z, condition, sinusoidal embedding of t / T); sampling is deterministic DDIM.
"""
from __future__ import annotations

import math

import torch
from torch import nn

from priors.encoder import PointEncoder, mlp


def time_embedding(t: torch.Tensor, dim: int) -> torch.Tensor:
    """t (B,) in [0, 1] -> (B, dim) sinusoidal features."""
    half = dim // 2
    freqs = torch.exp(-math.log(10000.0) * torch.arange(half, device=t.device) / max(half - 1, 1))
    angles = t[:, None] * 1000.0 * freqs[None]
    return torch.cat([angles.sin(), angles.cos()], dim=-1)


class LatentDiffusion(nn.Module):
    def __init__(self, encoder: PointEncoder, latent_dim: int, width: int = 512, layers: int = 3,
                 time_dim: int = 128, timesteps: int = 1000, beta_start: float = 1e-4, beta_end: float = 0.02):
        super().__init__()
        self.encoder, self.latent_dim, self.time_dim, self.timesteps = encoder, latent_dim, time_dim, timesteps
        self.denoiser = mlp([latent_dim + encoder.out_dim + time_dim] + [width] * (layers - 1) + [latent_dim], last_act=False,
                            per_shape=True)
        betas = torch.linspace(beta_start, beta_end, timesteps)
        self.register_buffer("alpha_bar", torch.cumprod(1.0 - betas, dim=0))

    def predict_x0(self, z_t: torch.Tensor, cond: torch.Tensor, t: torch.Tensor) -> torch.Tensor:
        """z_t (B, L), cond (B, C), integer steps t (B,) -> predicted clean latent (B, L)."""
        emb = time_embedding(t.float() / (self.timesteps - 1), self.time_dim)
        return self.denoiser(torch.cat([z_t, cond, emb], dim=-1))

    def loss(self, z0: torch.Tensor, points: torch.Tensor, generator: torch.Generator | None = None) -> torch.Tensor:
        """MSE of the x0 prediction at a random step; z0 (B, L) are the VAE's latents of `points`."""
        b = z0.shape[0]
        # drawn by the (CPU) generator, then moved: the same draws on every device
        t = torch.randint(0, self.timesteps, (b,), generator=generator).to(z0.device)
        noise = torch.randn(z0.shape, generator=generator).to(z0.device)
        ab = self.alpha_bar[t].unsqueeze(-1)
        z_t = ab.sqrt() * z0 + (1 - ab).sqrt() * noise
        return (self.predict_x0(z_t, self.encoder(points), t) - z0).pow(2).mean()

    @torch.no_grad()
    def sample(self, points: torch.Tensor, steps: int = 20, valid: torch.Tensor | None = None,
               generator: torch.Generator | None = None, noise: torch.Tensor | None = None) -> torch.Tensor:
        """DDIM (eta = 0) from pure noise to a latent (B, L), conditioned on points (B, N, 3).
        `noise` (B, L) gives the starting noise (e.g. one seeded draw per row), else `generator` draws it."""
        cond = self.encoder(points, valid)
        z = (noise.clone() if noise is not None else
             torch.randn(points.shape[0], self.latent_dim, generator=generator)).to(points.device)
        ts = torch.linspace(self.timesteps - 1, 0, steps).round().long().tolist()
        for i, t in enumerate(ts):
            tt = torch.full((points.shape[0],), t, dtype=torch.long, device=points.device)
            x0 = self.predict_x0(z, cond, tt)
            ab = self.alpha_bar[t]
            eps = (z - ab.sqrt() * x0) / (1 - ab).sqrt().clamp_min(1e-8)
            ab_next = self.alpha_bar[ts[i + 1]] if i + 1 < len(ts) else torch.tensor(1.0)
            z = ab_next.sqrt() * x0 + (1 - ab_next).sqrt() * eps
        return z
