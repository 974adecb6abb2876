# A prior for real scans (issue: GrabS on real scans): the shipped prior (weights/prior_synthetic.pt, recipe
# `prior_grid_floor_tune_wall`) fine-tuned, both networks, on scan-like inputs: each object is seen as a
# scanner sees it, ray-cast partial views from 1-12 cameras (occlusion, no underside, no back), still
# cluttered and with the lineage's negatives. lr 1e-3, 1e-4 from step 1000; the stage ends with the weights
# of the best validation AUC. The verdict on real scans reads scene metres through
# `prior.objectness.input_scale` (configs/experiment/scans.yaml).
#   python -m src.train prior experiment=prior_scans run.name=prior-scans
extends: prior_grid_floor_tune_wall
data:
  objects:
    partial: {occlusion: true}
prior:
  init_from: weights/prior_synthetic.pt
  iterations: 2000
