# S3DIS rooms (Area_N/<room>/Annotations/*.txt), cross-dataset chairs. Merged over _base.yaml.
name: s3dis
kind: s3dis
root: null                 # folder holding Area_1 ... Area_6
areas: [1, 2, 3, 4, 5, 6]
categories: [chair]
chamfer_threshold: 0.16
objects: {source: shapenet}
scenes: {train: 0, val: 0, test: 272}
segmentation: {eval_class_ids: [9]}   # chair mode (docs/design.md §4)
