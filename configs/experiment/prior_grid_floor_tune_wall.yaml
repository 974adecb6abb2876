# The recipe of the shipped prior's last step (docs/prior_recipe.md).
#
# The recipe of the shipped prior (weights/prior_synthetic.pt; weights/README.md): its last step, a
# fine-tune of both networks of the bundle `vg-floor-tune-share` on the quick data. The commands of
# every step before it, each this file with overrides: docs/prior_recipe.md.
#   python -m src.train prior experiment=prior_grid_floor_tune_wall run.name=vg-floor-tune-wall
extends: quick
data:
  objects:
    clutter:
      p_cut: 0.5                   # completion: f_G sees one side of a vertical cut, its target is the whole shape
      cut_keep: [0.75, 0.95]       # the cuts keep most of the object (the half-object negatives keep less)
      max_fragment_ratio: 0.3      # the clutter's fragments replace at most 30% of an object's points
prior:
  kind: ae                         # as prior=ae: a deterministic latent (so no KL term)
  init_from: runs/vg-floor-tune-share/checkpoints/prior.pt
  stages: [generative]             # f_R stays the bundle's, frozen
  latent_norm: none
  kl_warmup: 0
  clutter_warmup: 0                # the starting f_G is trained: no schedules
  encoder: {shape_kind: voxel}     # an occupancy CNN
  decoder: {kind: grid, width: 64, n_blocks: 2, latent_scale: 1.0}   # a feature-grid decoder
  negatives:                       # targets with no surface for what is not one object
    p: 0.2                         # room structure alone
    partial: {p: 0.3}              # one side of a vertical cut keeping part of an object
    mixture: {p: 0.15}             # pieces of 2-3 objects side by side
    on_floor: {p: 0.2, keep: [0.2, 1.0], floor_share: [0.4, 0.65], p_wall: 0.5}   # an object with much floor, a wall behind it in half
  sdf_loss: {balance_sign: true}   # inside and outside queries weigh half each
  ema_decay: 0.999                 # validation and the bundle use the weights' moving average
  lr_milestones: [1000]            # lr 1e-3, then 1e-4
  iterations: 2000
  checkpoint_every: 500
  validation: {every: 250, objects_per_class: 10, non_objects_per_kind: 20, select: best}   # ends with the best AUC's weights
