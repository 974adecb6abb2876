# `prior_grid_sym` with two of our options, in progress (not shipped; docs/measurements/stage1.md,
# session of 2026-12-18 (4th)): f_G's lr drops to 1e-4 at step 3500, where the validation AUC of
# the run vg-sym peaked (0.88) before falling to 0.83 by step 6000, and the stage ends with the
# weights of its best validation AUC (kept in checkpoints/generative_best.pt).
#   python -m src.train prior experiment=prior_grid_best run.name=vg-sym-best
extends: prior_grid_sym
prior:
  lr_milestones: [3500]
  iterations: 6000
  validation: {select: best}
