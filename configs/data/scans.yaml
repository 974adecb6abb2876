# A folder of your own scans, labelled or not (src/data/loaders/scans.py: .npz, .ply, VoteNet *_vert.npy,
# ScanNet and S3DIS scene folders), z up, in metres. Every split is the whole folder: discovery and
# self-training see the scans' points and colours only; the test split (the evaluation) reads their labels
# where they exist. Merged over _base.yaml.
name: scans
kind: scans
root: null                 # the folder of scans
label_map: null            # ScanNet scene folders: scannetv2-labels.combined.tsv (default: looked up beside them)
chamfer_threshold: 0.10    # δ_c in the prior's units (prior.objectness.input_scale maps metres to them)
container_max_height: 1.8  # m above the floor (authors' value for real scans)
object_size_bounds: {min_spread: 0.15, max_spread: 2.0, max_height: 1.8}   # m; indoor furniture, not only chairs
segmentation:
  n_queries: 50
  min_points: 100
  # class-agnostic on the ScanNet benchmark's 18 instance classes (NYU40 ids; walls, floors and the rest void)
  eval_class_ids: [3, 4, 5, 6, 7, 8, 9, 10, 11, 12, 14, 16, 24, 28, 33, 34, 36, 39]
  chair_class_id: 5        # the table's chair-mode rows (NYU40 chair; null: none)
scenes: {train: 100000, val: 100000, test: 100000}   # at most this many of the folder's scans per split
