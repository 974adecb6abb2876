# Actor-critic of the container agent (paper §3.3). Shared by every policy kind.
kind: null                 # transformer | pointnet | random
n_points: 1024             # container points fed to the policy
feature_dim: 128           # backbone features projected to this width
trunk_hidden: 256
