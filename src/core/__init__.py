"""The ground floor's base: config and its ranges, errors, atomic writes, checkpoints, seeding, devices,
distributed set-up, run folders and their locks, logging."""
