"""Orchestration only: the data, prior and seg stage loops and the pipelines over every stage."""
