# Stage 1 object-centric network (paper §3.2, appendix A). Shared by every prior kind.
kind: null                 # vae | ae | diffusion
pretrained: null           # a prior bundle for the pipeline: its prior stage then only evaluates it and stage 2
                           # uses it (null: the pipeline trains one; `train prior` always trains)
encoder:                   # PointNet++ set abstraction + self-attention after each level
  n_points: 1024           # input points per object
  sa_npoints: [512, 128, 32]
  sa_radii: [0.1, 0.2, 0.4]
  sa_nsample: [32, 32, 32]
  sa_widths: [64, 128, 256]
  attention_heads: 4
  out_dim: 256             # global feature (paper 128, authors 256)
  shape_kind: pointnet2    # f_G's encoder: pointnet2 (paper) | voxel, our option: a 3D CNN on the occupancy of
                           # the canonical points (priors/voxel_encoder.py); f_R always uses PointNet++
  voxel:                   # shape_kind=voxel only
    resolution: 32         # occupancy cells per axis (4 * 2^k: stride-2 convolutions down to 4^3)
    extent: 0.8            # over [-extent, extent]^3 of the centred canonical frame
    width: 16              # channels of the first stride-2 convolution (then 2x, then 4x)
orientation:               # f_R: yaw + small pitch/roll
  max_tilt_deg: 15.0
  canonical_points_loss: true   # authors' extra term: mean L2 of canonicalised points
  l1_weight: 0.1           # weight of the wrapped-angle L1 beside the (sin, cos) error (see priors/orientation.py)
  symmetric_loss: false    # our option: each object's loss against the nearest of its symmetric turns
                           # (quarter turns that map it onto itself, priors/symmetry.py)
  hidden: 128
  lr: 1.0e-4
  batch_size: 32
  iterations: 100000       # our choice: the paper reports 8 GPU hours, not a step count
latent_dim: 128
decoder:                   # EFEM DecoderCat: pre-activation residual MLP over concat(z, xyz)
  kind: mlp                 # mlp (paper) | grid, our option: z -> 3D feature grid, a narrow MLP per query
                            # on its interpolated feature and xyz (priors/grid_decoder.py)
  width: 256                # the MLP's units (grid: the query MLP's)
  n_blocks: 5
  grid:                     # decoder.kind=grid only
    resolution: 16          # feature-grid nodes per axis (4 * 2^k)
    channels: 16            # features per node
    extent: 0.8             # the grid spans [-extent, extent]^3 of the centred canonical frame
  fourier_frequencies: 0    # our option: > 0 encodes xyz with sin/cos of 2^k pi xyz (0 = paper)
  latent_scale: 1.0         # our option: z is multiplied by this before the decoder (1 = paper)
sdf_loss:
  n_queries: 5000
  near_fraction: 0.9
  far_error: 0.1           # errors >= this are weighted far_weight
  far_weight: 0.5
  balance_sign: false      # our option: per shape, inside and outside queries weigh half the loss each (false = paper)
kl_weight: 1.0e-4
clutter_warmup: 0          # our option: f_G starts on clean inputs; clutter probabilities are 0 for the first
                           # quarter of this many iterations, then ramp linearly to the configured ones (0 = paper)
kl_warmup: 0               # our option: same schedule for the KL weight (0 = paper: constant kl_weight)
latent_norm: none          # our option: none (paper) | batch: mu standardised over the batch (BatchNorm, running stats at eval)
latent_norm_batches: 50    # with latent_norm=batch: training batches that re-measure its statistics after training
negatives:                 # our option: training samples of room structure only (a floor patch, maybe one or
  p: 0.0                   # two walls) with probability p, whose SDF target is +empty_sdf everywhere (no
  empty_sdf: 0.1           # surface), so structure alone reconstructs to nothing (0 = paper)
  size: [0.6, 1.6]         # floor patch side lengths
  wall_height: 1.2
  partial:                 # our option: with probability p (0 = paper) a sample is the side of a vertical cut
    p: 0.0                 # through an object keeping a fraction U(keep) of its points, with the same
    keep: [0.25, 0.6]      # no-surface target: part of an object reconstructs to nothing
  mixture:                 # our option: with probability p (0 = paper) a sample is pieces of 2-3 objects side by
    p: 0.0                 # side (each U(0.3, 1) of its object, scaled U(scale)), none holding more than
    max_share: 0.6         # max_share of the points, with the no-surface target: no single object, nothing
    scale: [0.6, 1.0]
  on_floor:                # our option: with probability p (0 = paper) a sample is what a container placed
    p: 0.0                 # off-centre over an object on the floor holds: the object's points inside a
    keep: [0.2, 0.7]       # vertical cylinder of radius U(radius) keeping U(keep) of it, and a U(floor_share)
    radius: [0.4, 0.7]     # fraction of floor points over the cylinder's disc, with the no-surface target
    floor_share: [0.3, 0.6]
    p_wall: 0.0            # and with this probability a wall of the room's height just behind the object
init_from: null            # our option: a prior bundle whose networks (init_networks) start this run (fine-tuning);
                           # a stage that resumes from its own checkpoint takes that instead
init_networks: [orientation, generative]   # which of the bundle's networks init_from loads (f_R, f_G)
logvar_init: null          # our option: initial log sigma^2 of the VAE posterior (null = PyTorch init, paper)
ema_decay: 0.0            # our option (0 = paper): validation and the bundle use an exponential moving average
                          # of the weights with this decay (e.g. 0.999), kept in the stage checkpoints
lr: 1.0e-4
lr_milestones: []          # our option ([] = paper: constant): f_G's lr is multiplied by lr_decay at each of
lr_decay: 0.1              # these iterations (set from the iteration, so a resumed run follows the same schedule)
grad_clip: 4.0
batch_size: 32
iterations: 200000         # our choice: the paper reports 21 GPU hours for f_G, not a step count
checkpoint_every: 500      # iterations between atomic checkpoints
log_every: 50
stages: [orientation, generative]   # diffusion appends its own stage
diffusion:                 # used by prior=diffusion only
  timesteps: 1000
  beta_start: 1.0e-4
  beta_end: 0.02
  denoiser_width: 512
  denoiser_layers: 3
  time_embedding_dim: 128
  ddim_steps: 20
  lr: 1.0e-4
  iterations: 100000       # our choice (trained on top of the frozen VAE)
mesh:
  grid_resolution: 32      # marching cubes on [-1, 1]^3 (exact grid coordinates)
  grid_extent: 1.0
  n_surface_samples: 4096
objectness:                # the reward test (docs/design.md §2, steps 1-4) used to judge the prior
  sdf_threshold: 0.02      # δ_d (δ_c depends on the data: data.chamfer_threshold)
  reweight_rounds: true    # two rounds: exp(-5|sdf|) cut 0.2, then exp(-20|sdf|) cut 0.15
  min_candidate_points: 50
  input_scale: null        # our option (null = off, paper: the points as they are): the centred points times this
                           # number are the networks' input (scene metres -> the prior's unit-size objects), or
                           # extent: each set scaled so that its largest bounding-box side is 1
  latent_check:            # our option (off = paper): the candidate's latent must also be typical of single
    enabled: false         # objects (priors/latent_reference.py), fitted on training objects after training
    k: 5                   # neighbours of the mean k-NN distance
    quantile: 0.95         # threshold: this quantile of the reference codes' own (leave-one-out) distances
    objects_per_class: 50  # training objects per class in the reference
evaluation:
  objects_per_class: 20    # held-out test objects per class
  non_objects_per_kind: 20
validation:                # learning curves on the target: the verdict on a fixed, seeded set of
  every: 0                 # the validation split, logged to validation.csv every this many iterations
  split: val               # of every stage (0 = off), against training wall time; f_R's stage logs its yaw errors
  objects_per_class: 8
  non_objects_per_kind: 10
  select: last             # our option (last = the paper): best = a stage ends with the weights of its best
                           # validation (verdict AUC; f_R: median yaw error), kept in checkpoints/<stage>_best.pt
service:                   # the priors service that scores containers for the RL reward (priors/service.py)
  coarse_to_fine: true     # SDF volume evaluated near the level set only (same mesh as the dense grid)
  lipschitz: 2.0           # refinement margin's slope bound: measured max gradient of a fitted decoder 1.5
  cache_entries: 100000    # verdict cache bound (scene, quantised container state); 0 = no cache
oracle:                    # prior=oracle only: ground-truth verdicts for diagnostics, never for results
  coverage: 0.9            # positive when this fraction of the majority instance lies in the container
  purity: 0.8              # ... and it holds this fraction of the container's object points (one object)
