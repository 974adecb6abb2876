"""The label_id a prediction carries in the ScanNet layout (light: the segment command's flags read it
before torch is imported)."""
from __future__ import annotations

from src.core.errors import GrabsError
from src.data.scannet_ids import SCANNET_INSTANCE_IDS

# The label_id of class-agnostic predictions. ScanNet's evaluate_semantic_instance.py scores only the 18
# SCANNET_INSTANCE_IDS and matches a prediction only to ground truth of its own label, so class-agnostic
# masks labelled chair (NYU40 5) are scored in its chair row: the paper's ScanNet protocol, where every
# prediction counts as a chair (docs/design.md §4). `python -m src.segment --label-id` picks another.
AGNOSTIC_LABEL_ID = 5


def scored_label_id(label_id: int) -> int:
    """`--label-id`: one of the ids ScanNet's evaluator scores (SCANNET_INSTANCE_IDS), else a GrabsError."""
    if label_id not in SCANNET_INSTANCE_IDS:
        raise GrabsError(f"--label-id {label_id}: ScanNet's evaluator scores only "
                         f"{', '.join(map(str, SCANNET_INSTANCE_IDS))}")
    return label_id
