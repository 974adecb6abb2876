# `prior_grid_floor_tune_partial` with the on-floor negatives over the whole range of the object
# (the cylinder keeps 20-100% of it) and 40-65% floor points: a set that is mostly floor is not an
# object, however whole the object beside it. Measured reason: the room crops the fine-tunes still
# accepted held 73% of one object on average beside 47% floor (docs/measurements/stage1.md).
#   python -m src.train prior experiment=prior_grid_floor_tune_share run.name=vg-floor-tune-share
extends: prior_grid_floor_tune_partial
prior:
  negatives:
    on_floor: {p: 0.2, keep: [0.2, 1.0], floor_share: [0.4, 0.65]}
