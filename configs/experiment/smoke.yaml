# Seconds, for tests: tiny sizes everywhere, no wandb, no progress bars.
run:
  wandb: disabled
  progress: false
data:
  objects:
    per_class: {train: 4, val: 2, test: 2}
    n_surface: 2000
    n_near: 1000
    n_uniform: 1000
    mesh_resolution: 32
    partial: {n_points: 256, image_size: 24}
  rooms: {n_points: 4000}
  scenes: {train: 3, val: 1, test: 2}
