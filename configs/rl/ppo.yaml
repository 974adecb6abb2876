# Stage 2 discovery: container agents trained with PPO, rewarded by the frozen prior.
n_agents: 50               # blocks (= agents) per scene; authors use 10 on synthetic rooms
block_radius: 2.0          # m, xy distance from the block anchor
container:
  init_radius: 1.5         # authors 1.5 (paper C_d = 2.0)
  min_radius: 0.15
  max_radius: 1.5
  max_height: null         # m above the floor; null = the dataset's data.container_max_height
  min_points: 50           # a move leaving <= this many points inside is rejected
  floor_margin: null       # our option (null = off, paper): containers leave out points within this height of the floor
  structure:               # our option (distance null = off, paper): containers leave out the room's large planes
    distance: null         # (floor, walls; envs/structure.py): points within this many m of a RANSAC plane
    min_fraction: 0.05     # a plane counts while it holds this share of the scene's points ...
    min_extent: 1.5        # ... and spans this many m
    max_planes: 8
move_step: 0.3             # Δs
resize_ratio: 0.75         # ×0.75 / ÷0.75
max_steps: 8
reward:                    # the verdict itself: prior.objectness and data.chamfer_threshold; every check of it
                           # (those below, data.object_size_bounds): one VerdictSettings, priors/verdict_settings.py
  positive: 10.0
  negative: -1.0
  size_checks: true        # the dataset's data.object_size_bounds (real scans: spread 0.15–0.6 m, height <= 1.8 m; synthetic: none)
  superpoint_vote: true
  cap_margin: null         # our option (null = off, paper): a candidate whose top is within this of the container's
                           # height cap is cut by the container (walls are), so negative
  min_height: null         # our option (null = off, paper): a candidate less tall than this is flat (a floor patch): negative
  split:                   # our option (share null = off, paper): a candidate whose points fall into pieces more than
    share: null            # `gap` median point spacings apart, the second largest holding >= `share` of them, is
    gap: 3.0               # several objects: negative (src/geometry/pieces.py)
  side:                    # our option (margin null = off, paper): a candidate with >= `share` of its points within
    margin: null           # `margin` (m) of the container's side is cut by the side: negative (priors/side_cut.py)
    share: 0.05
ppo:
  clip: 0.2
  gae_lambda: 0.5
  gamma: 0.9
  entropy_coef: 0.1
  critic_coef: 1.0
  lr: 1.0e-4
  epochs: 4
  minibatch_size: 64
  drop_failed_fraction: 0.9  # drop 90% of failed trajectories (authors; 0 keeps all) ...
  drop_failed_min: 10        # ... when more than this many failed trajectories are in the rollout
  grad_clip: 1.0           # our choice (gradient-norm clip of each PPO step)
iterations: 450            # training scenes visited, one PPO update each
masks:
  merge_iou: 0.5
  containment: 0.8
  min_hits: 1              # our option: train on merged masks found by at least this many positives (1: all, the paper)
prior_checkpoint: null     # the frozen prior: runs/<prior run>/checkpoints/prior.pt (not needed for prior=oracle)
checkpoint_every: 1        # iterations between (buffer flush + atomic checkpoint); joint training reads flushed masks
collector:                 # our option: collection across processes (src/rl/collection.py, torchrl's collectors)
  workers: 1               # envs in as many worker processes, each with its own priors service; 1 = one process
  backend: process         # workers > 1: process (MultiSyncCollector, this host) | distributed (DistributedCollector, gloo)
  launcher: mp             # backend=distributed: mp (nodes on this host) | submitit (SLURM jobs, other hosts)
  tcp_port: 10003          # backend=distributed: the trainer's (rank 0's) port
  slurm:                   # launcher=submitit: each node's SLURM job (submitit's executor options)
    timeout_min: 1440
    slurm_partition: null  # null: the cluster's default partition
    slurm_cpus_per_task: 8
    slurm_gpus_per_node: 0
  priors: local            # workers > 1: local (a priors service in each worker) | shared (the trainer serves the prior
                           # to all workers over torch.distributed.rpc and batches their requests: priors/shared_service.py)
  priors_port: 10013       # priors=shared: the trainer's RPC port
                           # (unauthenticated pickle over torch RPC: keep it on a trusted network; docs/safety.md)
joint: false               # true: a segmentation step on the buffer's masks after every PPO update (shared backbone)
buffer:                    # the pseudo-mask replay buffer (src/masks/buffer.py)
  capacity: 100000         # stream entries (then the oldest are overwritten; the merged store keeps all)
  max_scene_points: 262144 # masks are packed bits over at most this many scene points
