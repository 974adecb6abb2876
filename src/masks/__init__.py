"""Pseudo masks: the replay buffer the discovery stage writes (`buffer`) and the store the segmentation
stage reads (`store`)."""
