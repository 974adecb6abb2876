# `prior_grid`'s f_G recipe on the f_R trained with the symmetric loss (weights/fr-sym.prior.pt, the
# run fr-sym of configs/experiment/prior_orientation.yaml at 8000 iterations), in progress (not
# shipped; docs/measurements/stage1.md, session of 2026-12-18 (3rd)).
#   python -m src.train prior experiment=prior_grid_sym run.name=vg-sym
extends: prior_grid
prior:
  init_from: weights/fr-sym.prior.pt
