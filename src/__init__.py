"""grabs: GrabS (ICLR 2025) — unsupervised 3D object segmentation with a generative embodied agent."""
