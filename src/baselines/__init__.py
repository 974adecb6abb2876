"""Baselines of the results table, each a `predict(scene) -> (masks (K, N) bool, scores (K,))`
evaluated by the same code as the method (src/evaluation/seg.py `evaluate_predictor`)."""
