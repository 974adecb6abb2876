# `prior_grid_floor_tune` with twice the half-object negatives (partial p 0.3 instead of 0.15): the
# fine-tune's half objects were accepted more and more with its steps (5% -> 50% on validation).
#   python -m src.train prior experiment=prior_grid_floor_tune_partial run.name=vg-floor-tune-partial
extends: prior_grid_floor_tune
prior:
  negatives:
    partial: {p: 0.3}
