# Segmentation branch (Mask3D head over the shared sparse U-Net backbone), trained on pseudo masks.
targets: pseudo            # pseudo | gt (gt = supervised upper bound, labelled as such)
backbone:
  voxel_size: 0.05         # m
  widths: [32, 64, 128, 256, 256]
  out_dim: 128
  backend: torch           # torch (CPU-capable) | spconv (GPU)
head:
  n_queries: 50            # 10 for synthetic rooms
  n_heads: 8
  ffn_dim: 1024
  n_layers: 1
loss:
  class_weight: 2.0
  bce_weight: 5.0
  dice_weight: 2.0
  no_object_weight: 0.1
lr: 1.0e-4
weight_decay: 0.0
batch_size: 8
epochs: 450
inference:
  mask_threshold: 0.5
  min_points: 100          # 0 for synthetic rooms
augment:
  z_rotation: true
  flips: true
  scale: [0.9, 1.1]
  xy_shift: 0.5
