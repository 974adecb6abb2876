# The recipe of the shipped prior's f_G (weights/prior_synthetic.pt; weights/README.md): `prior_grid_partial`,
# and besides parts of objects, pieces of 2-3 objects side by side (none holding more than 60% of the
# points) have the no-surface target, and the clutter's fragments replace at most 30% of an object's
# points (not 60%), so that an input whose largest object holds under 60% is no longer taught to
# reconstruct that object. The run vg-mixture peaked at step 2500 (validation AUC 0.904) and fell
# after; the stage ends at 3500 with the weights of step 2500 (docs/measurements/stage1.md).
#   python -m src.train prior experiment=prior_grid_mixture run.name=vg-mixture
extends: prior_grid_partial
data:
  objects:
    clutter: {max_fragment_ratio: 0.3}
prior:
  iterations: 3500
  negatives:
    partial: {p: 0.15}
    mixture: {p: 0.15}
