# The negatives of the fine-tune `prior_grid_floor_tune_wall` from f_G's first step: the recipe of the
# shipped f_G (`prior_grid_mixture`, on the same f_R) with twice its half-object negatives and the
# on-floor negatives (whole range of the object, 40-65% structure, a wall behind the object in half
# of them), validated every 250 steps. Measured reason: the room crops the fine-tuned priors still
# accepted were mostly an object against a wall (docs/measurements/stage1.md).
#   python -m src.train prior experiment=prior_grid_wall run.name=vg-wall
extends: prior_grid_mixture
prior:
  negatives:
    partial: {p: 0.3}
    on_floor: {p: 0.2, keep: [0.2, 1.0], floor_share: [0.4, 0.65], p_wall: 0.5}
  validation: {every: 250}
