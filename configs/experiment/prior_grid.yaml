# A stage-1 f_G trained from scratch in the evaluation's conditions, in progress (not shipped;
# docs/measurements/stage1.md, session of 2026-12-18 (2nd)): f_G is the AE of `prior=ae` with our
# occupancy-CNN encoder and feature-grid decoder; f_R is the quick 3x prior's (tests/fixtures/quick_prior.pt).
# Inputs carry the quick clutter and, half of the time, a vertical cut (the target stays whole);
# a fifth of the samples are room structure alone, whose target is no surface.
#   python -m src.train prior experiment=prior_grid run.name=vg-cut05-neg
extends: quick
data:
  objects:
    clutter: {p_cut: 0.5}
prior:
  kind: ae                         # as prior=ae: a deterministic latent (so no KL term)
  init_from: tests/fixtures/quick_prior.pt
  init_networks: [orientation]
  stages: [generative]
  latent_norm: none
  kl_warmup: 0
  clutter_warmup: 1500             # clean inputs for 375 steps, the full clutter from 1500
  encoder: {shape_kind: voxel}
  decoder: {kind: grid, width: 64, n_blocks: 2, latent_scale: 1.0}
  negatives: {p: 0.2}
  sdf_loss: {balance_sign: true}
  ema_decay: 0.999                 # validation and the bundle use the weights' moving average
  lr_milestones: [10000]           # lr 1e-3, then 1e-4 (the run vg-cut05-neg took this from step 6000 on)
  mesh: {grid_resolution: 48, grid_extent: 0.75}
  iterations: 30000
  checkpoint_every: 500
  validation: {every: 500, objects_per_class: 10, non_objects_per_kind: 20}
