# Diagnostics only: the reward answered from ground-truth instances (priors/oracle.py), to measure
# the discovery agent and the segmentation branch in isolation. Nothing to train.
kind: oracle
stages: []
