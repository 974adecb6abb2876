# GrabS-Diffusion: latent diffusion in the VAE's latent space, conditioned on the input shape.
kind: diffusion
stages: [orientation, generative, diffusion]
