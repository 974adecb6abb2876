# Seconds, for the tests: tiny sizes everywhere, no wandb, no progress bars.
logger: csv
run:
  progress: false
data:
  objects:
    per_class: {train: 4, val: 2, test: 2}
    n_surface: 2000
    n_near: 1000
    n_uniform: 1000
    mesh_resolution: 32
    partial: {n_points: 256, image_size: 24}
  rooms: {n_points: 4000}
  scenes: {train: 3, val: 1, test: 2}
prior:
  encoder: {n_points: 128, sa_npoints: [32, 8], sa_radii: [0.2, 0.4], sa_nsample: [8, 8], sa_widths: [16, 32], out_dim: 32}
  orientation: {iterations: 2, batch_size: 4, hidden: 16}
  latent_dim: 16
  decoder: {width: 32, n_blocks: 2}
  sdf_loss: {n_queries: 256}
  iterations: 2
  batch_size: 4
  checkpoint_every: 1
  log_every: 1
  diffusion: {iterations: 2, denoiser_width: 32, time_embedding_dim: 16, ddim_steps: 3}
  mesh: {grid_resolution: 16, n_surface_samples: 512}
  evaluation: {objects_per_class: 1, non_objects_per_kind: 1}
seg:
  backbone: {widths: [8, 16], out_dim: 16}
  head: {hidden_dim: 16, n_heads: 2, ffn_dim: 32, max_attention_points: 256}
  batch_size: 2
  epochs: 2
policy: {n_points: 128, feature_dim: 16, trunk_hidden: 32}
rl:
  n_agents: 4
  iterations: 2
  checkpoint_every: 1
  ppo: {epochs: 1, minibatch_size: 16}
