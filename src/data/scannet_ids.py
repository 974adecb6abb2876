"""The ScanNet benchmark's class ids, without the readers' imports (the segment command's flags read them)."""

# The ScanNet benchmark's 18 instance classes as NYU40 ids (cabinet, bed, chair, sofa, table, door, window,
# bookshelf, picture, counter, desk, curtain, refrigerator, shower curtain, toilet, sink, bathtub,
# other furniture); walls (1), floors (2) and every other id are void in its evaluation.
SCANNET_INSTANCE_IDS = (3, 4, 5, 6, 7, 8, 9, 10, 11, 12, 14, 16, 24, 28, 33, 34, 36, 39)
