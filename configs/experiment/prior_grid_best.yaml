# The recipe of the f_G shipped before `prior_grid_mixture` (run vg-sym-best; weights/README.md): `prior_grid_sym`
# with two of our options. f_G's lr drops to 1e-4 at step 3500, where the validation AUC of the run
# vg-sym peaked (0.88) before falling to 0.83 by step 6000, and the stage ends with the weights of
# its best validation AUC (kept in checkpoints/generative_best.pt): those of step 3500.
#   python -m src.train prior experiment=prior_grid_best run.name=vg-sym-best
extends: prior_grid_sym
prior:
  lr_milestones: [3500]
  iterations: 4500
  validation: {select: best}
