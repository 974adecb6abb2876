# Uniform random actions (paper ablation (3)); nothing is trained.
kind: random
