"""Shared infrastructure: config, errors, atomic writes, checkpoints, seeding, run directories, logging, the pseudo-mask store."""
