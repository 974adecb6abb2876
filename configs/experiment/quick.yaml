# A meaningful run on 2 CPU cores: fewer and smaller samples, same method.
data:
  objects:
    per_class: {train: 200, val: 20, test: 40}
    n_surface: 20000
    n_near: 10000
    n_uniform: 10000
    mesh_resolution: 64
  scenes: {train: 200, val: 20, test: 50}
