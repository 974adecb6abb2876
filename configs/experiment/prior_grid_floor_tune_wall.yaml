# The recipe of the shipped prior's last step (weights/prior_synthetic.pt; weights/README.md): the bundle
# of `prior_grid_floor_tune_share` fine-tuned again, both networks, with a wall behind the object in half
# of the on-floor negatives. Measured reason: the room crops the earlier fine-tunes still accepted were
# mostly an object against a wall (30% wall points on average, against 2% in the rejected ones;
# docs/measurements/stage1.md). lr 1e-3, 1e-4 from step 1000; the stage ends with the weights of the
# best validation AUC (step 1500 of 2000 in the shipped run).
#   python -m src.train prior experiment=prior_grid_floor_tune_share run.name=vg-floor-tune-share
#   python -m src.train prior experiment=prior_grid_floor_tune_wall run.name=vg-floor-tune-wall
extends: prior_grid_floor_tune_share
prior:
  init_from: runs/vg-floor-tune-share/checkpoints/prior.pt
  negatives:
    on_floor: {p_wall: 0.5}
  iterations: 2000
