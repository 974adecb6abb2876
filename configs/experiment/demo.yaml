# `make demo`: the pipeline sized to finish in minutes on 2 CPU cores.
data:
  objects:
    per_class: {train: 50, val: 10, test: 20}
    n_surface: 10000
    n_near: 5000
    n_uniform: 5000
    mesh_resolution: 48
  scenes: {train: 20, val: 4, test: 8}
