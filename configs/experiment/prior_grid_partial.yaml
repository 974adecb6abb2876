# A lever on `prior_grid_best` (docs/measurements/stage1.md): a fifth of f_G's samples are part of an
# object (one side of a vertical cut keeping 25-60% of it) whose target is no surface, like the room
# structure negatives; the completion cuts keep 75-95%, so no cut fraction has both targets.
#   python -m src.train prior experiment=prior_grid_partial run.name=vg-partial
extends: prior_grid_best
data:
  objects:
    clutter: {cut_keep: [0.75, 0.95]}
prior:
  negatives:
    partial: {p: 0.2, keep: [0.25, 0.6]}
