# Segmentation branch (Mask3D head over the shared sparse U-Net backbone), trained on pseudo masks.
targets: pseudo            # pseudo | gt (gt = supervised upper bound, labelled as such)
pseudo_masks: null         # pseudo-mask store written by `train rl` (its runs/<run.name>/pseudo_masks); targets: pseudo
                           # needs it set (null is refused), `train pipeline` sets it to its own rl run's store
init_from: null          # our option: a segmentation bundle (e.g. weights/seg_synthetic.pt) whose weights start the
                         # network (fine-tuning); seg.backbone and seg.head must build the same network
seed: null                 # the network's init and epoch draws; null = the run's seed (the rooms always follow that)
network_seeds: 1           # our option, `train pipeline` only: each segmentation row is trained with this many network
                           # seeds (seed, seed + 1, ...) on the same targets and the table reports their mean (1: one, as the paper)
backbone:
  voxel_size: 0.05         # m
  widths: [32, 64, 128, 256, 256]
  out_dim: 128
  blocks_per_level: 1      # residual blocks per encoder level
  norm: layer              # layer | batch (LayerNorm keeps scenes of a batch independent)
  colour: false            # our option (false = the paper's geometry only): each point's RGB as 3 more input features;
                           # every training and segmented scene then needs colours (synthetic rooms: data.rooms.colours)
head:
  n_queries: null          # null = the dataset's data.segmentation.n_queries (50 real scans, 10 synthetic)
  hidden_dim: 128
  n_heads: 8
  ffn_dim: 1024
  n_layers: 1
  query_init: learned      # learned | fps
  max_attention_points: 2048   # cross-attention sees a subset this large (null: all points); masks cover all points
  subset_sampling: random  # random | fps: how that subset is drawn
  masked_attention: true   # each query attends only to the points its previous mask covers (all where it is empty)
  dropout: 0.0             # in the decoder layers' attention and feed-forward
  mask_position: false     # our option: add a Fourier encoding of xyz to the per-point mask features
loss:
  class_weight: 2.0
  bce_weight: 5.0
  dice_weight: 2.0
  no_object_weight: 0.1
  match_points: null       # Hungarian matching costs on this many random points per scene (Mask3D); null = all points
lr: 1.0e-4
weight_decay: 0.0
schedule: constant         # constant | onecycle (linear warm-up 5%, cosine decay to 0)
batch_size: 8
epochs: 450
grad_clip: 1.0
checkpoint_every: 1        # epochs between atomic checkpoints
inference:
  mask_threshold: 0.5
  min_points: null         # null = the dataset's data.segmentation.min_points (100 real, 0 synthetic)
  nms_iou: null            # our option (null = paper, no NMS): drop a mask whose IoU with a better-scoring one exceeds this
  piece_gap: null          # our option (null = paper): each mask splits into its connected pieces, each its own mask; pieces more than
                           # this many median point spacings apart (src/geometry/pieces.py)
augment:
  z_rotation: true
  flips: true
  scale: [0.9, 1.1]
  xy_shift: 0.5
evaluation:
  split: test
  min_points: 100          # ScanNet protocol: smaller predictions and GT instances are dropped
