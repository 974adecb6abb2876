# `make demo`: the pipeline sized to finish in minutes on 2 CPU cores.
data:
  objects:
    per_class: {train: 30, val: 10, test: 10}   # 20 train rooms of 4-8 objects; the prior evaluation takes 10 test objects per class
    n_surface: 10000
    n_near: 5000
    n_uniform: 5000
    mesh_resolution: 48
  scenes: {train: 20, val: 4, test: 8}
# every stage, sized to minutes: the shipped prior, and the quick networks trained briefly (a
# demonstration of the pipeline, not a result; `experiment=quick` is the meaningful CPU run). With
# prior.pretrained=null the prior below is trained too, for 200 iterations per network.
prior:
  pretrained: weights/prior_synthetic.pt   # the pipeline evaluates the shipped prior (weights/README.md); null trains one
  mesh: {grid_resolution: 48, grid_extent: 0.75}   # the verdict's marching-cubes grid, as the shipped prior was evaluated
  evaluation: {objects_per_class: 10, non_objects_per_kind: 10}   # a quick look; weights/README.md has the full table
  encoder: {n_points: 512, sa_npoints: [128, 32], sa_radii: [0.1, 0.2], sa_nsample: [16, 16], sa_widths: [64, 128], out_dim: 128}
  orientation: {iterations: 200}
  decoder: {width: 128, n_blocks: 3, fourier_frequencies: 4}
  sdf_loss: {n_queries: 1000}
  lr: 1.0e-3
  kl_weight: 1.0e-5
  logvar_init: -9.0
  kl_warmup: 200
  clutter_warmup: 200
  iterations: 200
  checkpoint_every: 100
  diffusion: {iterations: 200, denoiser_width: 256}
policy: {n_points: 512, feature_dim: 64, trunk_hidden: 128}
rl: {n_agents: 10, iterations: 20}   # 20 training rooms visited, so the branch has as many rooms as the supervised one
seg:
  backbone: {voxel_size: 0.1, widths: [16, 32, 64, 64], out_dim: 64}
  head: {hidden_dim: 64, n_heads: 4, ffn_dim: 256, n_layers: 2, max_attention_points: 1024, mask_position: true}
  lr: 1.0e-3
  schedule: onecycle
  batch_size: 4
  epochs: 30               # the supervised demo branch: AP50 11.1 after 10 epochs, 40.4 after 40; 30 keeps make demo under 15 min
  inference:
    nms_iou: 0.5     # mask NMS: +2.2 AP50 for the GrabS, random and supervised rows of a quick run
    piece_gap: 3.0   # each mask split into its pieces: +7.7 AP50 for the GrabS branch of a quick run (docs/measurements/stage2.md)
    mask_threshold: 0.1   # the branch's predictions match its own training targets best at 0.05-0.2 (no label needed)
baselines:
  efem: {n_seeds: 8, iterations: 2}
  random_containers: {per_scene: 10}
