# A lever on `prior_grid_best` (docs/measurements/stage1.md): its cuts keep 70-95% of an object
# instead of 40-80%, so f_G is no longer taught to complete half objects into whole ones (the
# evaluation's half-object kind keeps ~50%, and the shipped prior accepts 40% of them).
#   python -m src.train prior experiment=prior_grid_keep run.name=vg-keep70
extends: prior_grid_best
data:
  objects:
    clutter: {cut_keep: [0.7, 0.95]}
