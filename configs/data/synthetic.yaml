# Embedded default: procedural objects of the six synthetic classes and rooms built from them
# (paper appendix "Details of Our Synthetic Dataset"). Merged over _base.yaml.
name: synthetic
kind: synthetic
objects:
  partial: {occlusion: false}   # synthetic-room priors see full surfaces, still cluttered
segmentation: {n_queries: 10, min_points: 0}   # authors' settings for the synthetic rooms
object_size_bounds: null   # objects are unit-size here: the metre bounds of real scans do not apply
container_max_height: 1.05   # authors' cap for the synthetic rooms (objects are unit-size, walls 1.2)
