"""The discovery stage: trainer, collection across workers, the rollout's read-out, the joint step and
the reward's wiring from config."""
