# ScanNet v2 scenes (scans/<scene>/...), ShapeNet chairs for the prior. Merged over _base.yaml.
name: scannet
kind: scannet
root: null                 # folder holding scans/ (and scannetv2-labels.combined.tsv)
label_map: null            # default: <root>/scannetv2-labels.combined.tsv
categories: [chair]
chamfer_threshold: 0.14
objects: {source: shapenet}
scenes: {train: 1201, val: 312, test: 312}
segmentation: {eval_class_ids: [5]}   # chair mode (docs/design.md §4)
