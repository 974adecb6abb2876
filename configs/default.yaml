# grabs configuration root. Group choices below can be replaced on the command line
# (`data=scannet policy=pointnet experiment=quick`); any key can be overridden with a dotted
# path (`rl.ppo.clip=0.2`). Unknown keys and choices are errors. Paper values are the defaults.
defaults:
  data: synthetic        # configs/data/*.yaml
  prior: vae             # configs/prior/*.yaml
  policy: transformer    # configs/policy/*.yaml
  rl: ppo                # configs/rl/*.yaml
  seg: mask3d            # configs/seg/*.yaml
  experiment: paper      # configs/experiment/*.yaml, applied last: sizes and budgets, and the options beside
                         # the paper that an experiment turns on (listed in its header; paper turns on none)

seed: 0                  # every entry point derives all randomness from this
device: cpu              # cpu | cuda | cuda:N: where every stage runs its networks (src/core/device.py)
amp: "off"               # off | bf16 | fp16: mixed precision of the forward passes on CUDA (ignored on CPU)
logger: wandb            # csv | wandb | tensorboard: where a run's scalars go besides its own CSV files
                         # (torchrl.record.loggers; csv: the CSV files alone; src/core/run_logger.py)

run:
  root: runs             # run directories are created below this folder
  name: null             # default: <stage>-<experiment>-s<seed>-<timestamp>
  wandb: offline         # offline | online: wandb's mode when logger=wandb (no network by default)
  wandb_project: grabs
  progress: true         # tqdm progress bars
  deterministic: true    # torch's deterministic algorithms: the same seed gives the same run (false: maybe faster on a GPU)
  results: runs/results  # the pipeline writes its table to <results>/<experiment>/ (run.results=results: the
                         # committed tables of results/)
  allow_config_change: false  # true: resume a run whose config.yaml differs in keys that change the result
                         # (otherwise a one-line error naming them; docs/safety.md)

baselines:               # rows of the results table besides the method (python -m src.train pipeline)
  paper_reward: true     # the row of the agent trained with the paper's reward alone (stages rl_paper, seg_paper),
                         # run when the experiment turns on one of our agent options; false leaves it out
  synthetic_model: null  # data=scans: a segmentation bundle evaluated as it is beside the rows trained on the scans
  hdbscan: {min_cluster_size: 100, min_samples: 10, max_fraction: 0.3}   # clusters above this scene fraction are dropped
  efem: {n_seeds: 20, init_radius: 0.8, iterations: 3, margin: 1.2}      # seeded cylinders refined by the prior's inliers
  random_containers:     # ablation (3), src/baselines/random_containers.py
    mode: cylinders      # cylinders (paper): per_scene random cylinders per training scene | random_policy (ours):
                         # the agents' env with random actions (whatever policy.kind says), the same rooms, checks
                         # and verdicts per room
    per_scene: 50        # mode=cylinders: cylinders judged per training scene
