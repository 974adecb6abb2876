# A lever on the shipped recipe `prior_grid_mixture` (docs/measurements/stage1.md): besides its
# negatives, 15% of f_G's samples are what a container placed off-centre over an object on the floor
# holds (the object's points inside a vertical cylinder keeping 20-70% of it, and 30-60% floor points),
# with the no-surface target. Measured reason: the prior accepted such room crops, reconstructing the
# floor with the part of the object (a third of the validation room crops).
#   python -m src.train prior experiment=prior_grid_floor run.name=vg-floor
extends: prior_grid_mixture
prior:
  negatives:
    on_floor: {p: 0.15}
