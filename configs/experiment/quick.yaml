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
  encoder: {n_points: 512, sa_npoints: [128, 32, 8], sa_nsample: [16, 16, 8]}
  orientation: {iterations: 2500}
  decoder: {width: 128, n_blocks: 3}
  sdf_loss: {n_queries: 1000}
  iterations: 2500
  checkpoint_every: 250
  diffusion: {iterations: 1500, denoiser_width: 256}
