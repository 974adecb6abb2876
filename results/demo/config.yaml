seed: 0
device: cpu
amp: 'off'
run:
  root: runs
  name: demo
  wandb: offline
  wandb_project: grabs
  progress: true
  deterministic: true
  results: runs/results
  allow_config_change: false
baselines:
  paper_reward: false
  synthetic_model: null
  hdbscan:
    min_cluster_size: 100
    min_samples: 10
    max_fraction: 0.3
  efem:
    n_seeds: 8
    init_radius: 0.8
    iterations: 2
    margin: 1.2
  random_containers:
    mode: random_policy
    per_scene: 50
data:
  name: synthetic
  kind: synthetic
  root: null
  chamfer_threshold: 0.1
  cache_dir: data_cache
  categories:
  - chair
  - sofa
  - telephone
  - airplane
  - rifle
  - cabinet
  objects:
    source: procedural
    shapenet_root: null
    per_class:
      train: 30
      val: 10
      test: 10
    n_surface: 10000
    n_near: 5000
    n_uniform: 5000
    near_band: 0.1
    uniform_extent: 0.55
    mesh_resolution: 48
    partial:
      n_points: 1024
      min_views: 1
      max_views: 12
      image_size: 48
      fov_deg: 50.0
      distance:
      - 1.6
      - 2.4
      occlusion: false
    clutter:
      noise_std: 0.005
      p_fragments: 0.7
      max_fragment_ratio: 0.6
      p_plane: 0.5
      p_holes: 0.6
      max_holes: 3
      hole_radius:
      - 0.05
      - 0.15
      p_cut: 0.0
      cut_keep:
      - 0.4
      - 0.8
  rooms:
    n_points: 20000
    min_objects: 4
    max_objects: 8
    object_size: 1.0
    ground_long_side:
    - 4.0
    - 5.0
    aspect:
    - 0.6
    - 1.0
    wall_height: 1.2
    max_attempts: 1000
    scan_views: null
    contact: null
    colours: null
    oversample: 2.0
    object_splits:
      train: train
      val: val
      test: test
  container_max_height: 1.05
  object_size_bounds: null
  segmentation:
    n_queries: 10
    min_points: 0
    eval_class_ids: null
    chair_class_id: null
  scenes:
    train: 20
    val: 4
    test: 8
prior:
  kind: vae
  pretrained: weights/prior_synthetic.pt
  encoder:
    n_points: 512
    sa_npoints:
    - 128
    - 32
    sa_radii:
    - 0.1
    - 0.2
    sa_nsample:
    - 16
    - 16
    sa_widths:
    - 64
    - 128
    attention_heads: 4
    out_dim: 128
    shape_kind: pointnet2
    voxel:
      resolution: 32
      extent: 0.8
      width: 16
  orientation:
    max_tilt_deg: 15.0
    canonical_points_loss: true
    l1_weight: 0.1
    symmetric_loss: false
    hidden: 128
    lr: 0.0001
    batch_size: 32
    iterations: 200
  latent_dim: 128
  decoder:
    kind: mlp
    width: 128
    n_blocks: 3
    grid:
      resolution: 16
      channels: 16
      extent: 0.8
    fourier_frequencies: 4
    latent_scale: 0.1
  sdf_loss:
    n_queries: 1000
    near_fraction: 0.9
    far_error: 0.1
    far_weight: 0.5
    balance_sign: false
  kl_weight: 1.0e-05
  clutter_warmup: 200
  kl_warmup: 200
  latent_norm: batch
  latent_norm_batches: 50
  negatives:
    p: 0.0
    empty_sdf: 0.1
    size:
    - 0.6
    - 1.6
    wall_height: 1.2
    partial:
      p: 0.0
      keep:
      - 0.25
      - 0.6
    mixture:
      p: 0.0
      max_share: 0.6
      scale:
      - 0.6
      - 1.0
    on_floor:
      p: 0.0
      keep:
      - 0.2
      - 0.7
      radius:
      - 0.4
      - 0.7
      floor_share:
      - 0.3
      - 0.6
      p_wall: 0.0
  init_from: null
  init_networks:
  - orientation
  - generative
  logvar_init: -9.0
  ema_decay: 0.0
  lr: 0.001
  lr_milestones: []
  lr_decay: 0.1
  grad_clip: 4.0
  batch_size: 32
  iterations: 200
  checkpoint_every: 100
  log_every: 50
  stages:
  - orientation
  - generative
  diffusion:
    timesteps: 1000
    beta_start: 0.0001
    beta_end: 0.02
    denoiser_width: 256
    denoiser_layers: 3
    time_embedding_dim: 128
    ddim_steps: 20
    lr: 0.0001
    iterations: 200
  mesh:
    grid_resolution: 48
    grid_extent: 0.75
    n_surface_samples: 4096
  objectness:
    sdf_threshold: 0.02
    reweight_rounds: true
    min_candidate_points: 50
    input_scale: null
    latent_check:
      enabled: false
      k: 5
      quantile: 0.95
      objects_per_class: 50
  evaluation:
    objects_per_class: 10
    non_objects_per_kind: 10
  validation:
    every: 0
    split: val
    objects_per_class: 8
    non_objects_per_kind: 10
    select: last
  service:
    coarse_to_fine: true
    lipschitz: 2.0
    cache_entries: 100000
  oracle:
    coverage: 0.9
    purity: 0.8
policy:
  kind: transformer
  n_points: 512
  feature_dim: 64
  trunk_hidden: 128
  n_queries: 32
  n_heads: 8
  ffn_dim: 256
  n_layers: 1
rl:
  n_agents: 10
  block_radius: 2.0
  container:
    init_radius: 1.5
    min_radius: 0.15
    max_radius: 1.5
    max_height: null
    min_points: 50
    floor_margin: null
    structure:
      distance: 0.02
      min_fraction: 0.05
      min_extent: 1.5
      max_planes: 8
  move_step: 0.3
  resize_ratio: 0.75
  max_steps: 2
  reward:
    positive: 10.0
    negative: -1.0
    size_checks: true
    superpoint_vote: true
    cap_margin: null
    min_height: null
    split:
      share: 0.2
      gap: 3.0
    side:
      margin: 0.05
      share: 0.05
  ppo:
    clip: 0.2
    gae_lambda: 0.5
    gamma: 0.9
    entropy_coef: 0.01
    critic_coef: 1.0
    lr: 0.001
    epochs: 4
    minibatch_size: 64
    drop_failed_fraction: 0.9
    drop_failed_min: 10
    grad_clip: 1.0
  iterations: 20
  masks:
    merge_iou: 0.5
    containment: 0.8
    min_hits: 1
  prior_checkpoint: null
  checkpoint_every: 1
  collector:
    workers: 1
    backend: process
    launcher: mp
    tcp_port: 10003
    slurm:
      timeout_min: 1440
      slurm_partition: null
      slurm_cpus_per_task: 8
      slurm_gpus_per_node: 0
    priors: local
    priors_port: 10013
  joint: false
  buffer:
    capacity: 100000
    max_scene_points: 262144
seg:
  targets: pseudo
  pseudo_masks: null
  init_from: null
  seed: null
  network_seeds: 1
  backbone:
    voxel_size: 0.1
    widths:
    - 16
    - 32
    - 64
    - 64
    out_dim: 64
    blocks_per_level: 1
    norm: layer
    colour: false
  head:
    n_queries: 20
    hidden_dim: 64
    n_heads: 4
    ffn_dim: 256
    n_layers: 2
    query_init: learned
    max_attention_points: 1024
    subset_sampling: random
    masked_attention: true
    dropout: 0.0
    mask_position: true
  loss:
    class_weight: 2.0
    bce_weight: 5.0
    dice_weight: 2.0
    no_object_weight: 0.1
    match_points: null
  lr: 0.001
  weight_decay: 0.0
  schedule: onecycle
  batch_size: 4
  epochs: 30
  grad_clip: 1.0
  checkpoint_every: 1
  inference:
    mask_threshold: 0.1
    min_points: null
    nms_iou: 0.5
    piece_gap: 3.0
  augment:
    z_rotation: true
    flips: true
    scale:
    - 0.9
    - 1.1
    xy_shift: 0.5
  evaluation:
    split: test
    min_points: 100
choices:
  data: synthetic
  prior: vae
  policy: transformer
  rl: ppo
  seg: mask3d
  experiment: demo
