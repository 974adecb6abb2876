# `prior_grid_floor_tune_share` with a wall behind the object in half of the on-floor negatives:
# the room crops the fine-tunes still accepted were mostly an object against a wall (30% wall points
# on average, against 2% in the rejected ones; docs/measurements/stage1.md).
#   python -m src.train prior experiment=prior_grid_floor_tune_wall run.name=vg-floor-tune-wall
extends: prior_grid_floor_tune_share
prior:
  negatives:
    on_floor: {p_wall: 0.5}
  iterations: 1000             # the fine-tunes peaked at step 500 of 1500
