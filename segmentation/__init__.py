"""Segmentation branch: the shared sparse voxel U-Net backbone and the Mask3D-style head."""
