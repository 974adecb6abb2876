# A meaningful run on 2 CPU cores: fewer and smaller samples, same method.
data:
  objects:
    per_class: {train: 100, val: 20, test: 40}
    n_surface: 20000
    n_near: 10000
    n_uniform: 10000
    mesh_resolution: 64
  scenes: {train: 200, val: 20, test: 50}
prior:
  # two levels: measured here, a third level of 8 centroids stops f_R from learning in this budget
  encoder: {n_points: 512, sa_npoints: [128, 32], sa_radii: [0.1, 0.2], sa_nsample: [16, 16], sa_widths: [64, 128], out_dim: 128}
  orientation: {iterations: 2500}
  decoder: {width: 128, n_blocks: 3}
  sdf_loss: {n_queries: 1000}
  iterations: 2500
  checkpoint_every: 250
  diffusion: {iterations: 1500, denoiser_width: 256}
