# GrabS-VAE: variational latent, z = mu at evaluation.
kind: vae
