# GrabS-Diffusion: latent diffusion in the VAE's latent space, conditioned on the input shape.
kind: diffusion
diffusion:
  timesteps: 1000
  beta_start: 1.0e-4
  beta_end: 0.02
  predict: x0
  denoiser_width: 512
  denoiser_layers: 3
  time_embedding_dim: 128
  ddim_steps: 20
  lr: 1.0e-4
  epochs: 400
