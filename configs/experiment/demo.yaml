# Every stage of `quick`, sized to finish in minutes on 2 CPU cores (`make demo`).
#
# `make demo`: the pipeline of `experiment=quick`, with its agent and its options (listed in quick.yaml's
# header), sized to finish in minutes on 2 CPU cores: fewer rooms and objects, 20 RL iterations, one
# network per segmentation row, briefly trained, no paper-reward row. A demonstration of the
# pipeline, not a result; `experiment=quick` is the meaningful CPU run. With prior.pretrained=null
# the prior below is trained too, for 200 iterations per network.
extends: quick
data:
  objects:
    per_class: {train: 30, val: 10, test: 10}   # 20 train rooms of 4-8 objects; the prior evaluation takes 10 test objects per class
    n_surface: 10000
    n_near: 5000
    n_uniform: 5000
    mesh_resolution: 48
  scenes: {train: 20, val: 4, test: 8}
prior:
  evaluation: {objects_per_class: 10, non_objects_per_kind: 10}   # a quick look; weights/README.md has the full table
  orientation: {iterations: 200}
  kl_warmup: 200
  clutter_warmup: 200
  iterations: 200
  checkpoint_every: 100
  diffusion: {iterations: 200}
rl: {iterations: 20}       # 20 training rooms visited, so the branch has as many rooms as the supervised one
seg:
  epochs: 30               # the supervised demo branch: AP50 11.1 after 10 epochs, 40.4 after 40
  network_seeds: 1
baselines:
  efem: {n_seeds: 8, iterations: 2}
  paper_reward: false      # the quick table has the paper-reward row; here it would add two stages
