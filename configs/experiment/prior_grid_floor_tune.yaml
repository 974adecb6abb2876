# `prior_grid_floor` as a fine-tuning of the vg-mixture prior (both its networks), 1500 f_G steps
# with lr 1e-3 then 1e-4 from step 1000, validated every 250 steps. First train vg-mixture:
#   python -m src.train prior experiment=prior_grid_mixture run.name=vg-mixture
#   python -m src.train prior experiment=prior_grid_floor_tune run.name=vg-floor-tune
extends: prior_grid_floor
prior:
  init_from: runs/vg-mixture/checkpoints/prior.pt
  init_networks: [orientation, generative]
  clutter_warmup: 0
  iterations: 1500
  lr_milestones: [1000]
  validation: {every: 250}
