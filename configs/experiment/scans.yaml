# GrabS on a folder of your own scans (data.root=MY_SCANS).
#
# GrabS on a folder of your own scans (data=scans: z up, metres, labelled or not):
#   python -m src.train pipeline experiment=scans data.root=MY_SCANS
# discovery with the shipped prior on the scans' points, the segmentation branch trained on what the agent
# finds, every scan segmented (ScanNet export, pictures) and, where the scans carry labels, the table with
# random containers and the shipped synthetic model beside (src/stages/scans_pipeline.py; docs/real_scans.md).
# Its options beside the paper: those of `quick` (its header), and prior.objectness.input_scale=extent
# (each container's points at the prior's unit object size: crops of real objects accepted 42% against 20%
# in metres, verdict AUC 0.644 against 0.578; docs/real_scans.md).
extends: quick
defaults: {data: scans}
data:
  scenes: {train: 100000, val: 100000, test: 100000}   # every scan of the folder
prior:
  pretrained: weights/prior_synthetic.pt
  objectness: {input_scale: extent}
  evaluation: {non_objects_per_kind: 40}   # crops per kind of the prior's check on labelled scans
seg:
  backbone: {voxel_size: 0.05}   # m, the paper's (quick's 0.1 is for unit-size objects)
  head: {n_queries: 50}
  epochs: 60
  network_seeds: 1
rl:
  n_agents: 20
  iterations: 52                 # four visits of each of 13 scans
baselines:
  synthetic_model: weights/seg_synthetic.pt
