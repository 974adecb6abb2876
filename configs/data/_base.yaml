# Shared by every data choice; a choice's file is merged over this one.
name: null
kind: null                 # synthetic | npz | scannet | s3dis
root: null                 # a local copy of the dataset (or a folder of room .npz files)
chamfer_threshold: 0.10    # δ_c of the objectness verdict (authors: 0.10 synthetic, 0.14 ScanNet, 0.16 S3DIS)
cache_dir: data_cache      # generated objects and rooms are cached here, keyed by their parameters
categories: [chair, sofa, telephone, airplane, rifle, cabinet]
objects:
  source: procedural       # procedural | shapenet
  shapenet_root: null      # ShapeNetCore v2 root (<synset>/<model>/models/model_normalized.obj)
  per_class: {train: 1000, val: 100, test: 200}   # size of each split's object pool per class
  n_surface: 100000        # surface samples (with normals) per object
  n_near: 50000            # near-surface SDF samples, |d| <= near_band
  n_uniform: 50000         # uniform SDF samples in [-uniform_extent, uniform_extent]^3
  near_band: 0.1
  uniform_extent: 0.55
  mesh_resolution: 96      # marching-cubes grid for the exported mesh (pictures, ray casting)
  partial:                 # partial views for the prior's input (docs/design.md §1)
    n_points: 1024
    min_views: 1
    max_views: 12
    image_size: 48         # rays per view = image_size^2
    fov_deg: 50.0
    distance: [1.6, 2.4]   # camera distance from the object centre
    occlusion: true        # false: full surface (synthetic-room priors)
  clutter:                 # EFEM-style augmentation of the prior's input
    noise_std: 0.005
    p_fragments: 0.7
    max_fragment_ratio: 0.6
    p_plane: 0.5
    p_holes: 0.6
    max_holes: 3
    hole_radius: [0.05, 0.15]
    p_cut: 0.0             # our option (0 = paper): observe one side of a vertical plane only (the target stays whole)
    cut_keep: [0.4, 0.8]   # fraction of the object's points on the observed side
rooms:                     # synthetic room generation (appendix "Details of Our Synthetic Dataset")
  n_points: 20000
  min_objects: 4
  max_objects: 8
  object_size: 1.0          # every object's largest bbox extent in the room (authors: 0.25 x 4); "metric" (our
                            # option): each procedural object at its size as built, in metres
  ground_long_side: [4.0, 5.0]
  aspect: [0.6, 1.0]        # ground short/long side ratio
  wall_height: 1.2
  max_attempts: 1000        # placement attempts per object before the room is dropped
  scan_views: null          # our option (null = the paper's whole surfaces): only the points seen from this many cameras
                            # inside the room, as a real scan holds (src/data/scan_views.py); raise oversample with it
  contact: null             # our option (null = the paper's): the chance that an object is placed touching one placed
                            # before, facing it (a chair at a table), as real furniture stands
  colours: null             # our option (null = the paper's: no colours): per_class paints each room when it is loaded
                            # (a colour per class per room, src/data/room_colours.py), for seg.backbone.colour
  oversample: 2.0           # area-sample oversample x n_points, then farthest-point sampling
  # which object pool each room split draws from; the paper builds training rooms from
  # ShapeNet's *val* objects (so the prior never saw them): object_splits.train=val follows it
  object_splits: {train: train, val: val, test: test}
container_max_height: 1.8  # container height cap above the floor (authors: 1.8 m real scans, 1.05 synthetic)
object_size_bounds: {min_spread: 0.15, max_spread: 0.6, max_height: 1.8}   # reward size checks (m); null = off
segmentation:              # dataset defaults the seg config refers to when its value is null
  n_queries: 50
  min_points: 100
  eval_class_ids: null     # null = class agnostic (all instances); [id, ...] = those classes only (chair mode)
  chair_class_id: null     # data=scans: the semantic id of the table's chair-mode rows (null: none)
scenes: {train: 4000, val: 200, test: 1000}   # rooms generated (synthetic) or scenes used (real)
