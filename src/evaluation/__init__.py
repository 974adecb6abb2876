"""Metrics (ScanNet instance AP), the ScanNet export, and the evaluation of segmentation and RL runs."""
