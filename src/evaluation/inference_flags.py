"""Command-line flags that replace a segmentation bundle's post-processing (`seg.inference`), shared
by `python -m src.evaluate seg` and `python -m src.segment` (light: no torch import)."""
from __future__ import annotations

from src.core.config_ranges import range_of

INFERENCE_FLAGS = (("--mask-threshold", "mask_threshold", "a point is in a query's mask above this probability"),
                   ("--piece-gap", "piece_gap", "split each mask into its pieces at this gap in median spacings, "
                                                "or null for none"),
                   ("--nms-iou", "nms_iou", "mask NMS IoU, or null for none"))


def add_inference_arguments(parser) -> None:
    """The command-line flags that replace a bundle's `seg.inference` settings (default: the bundle's)."""
    for flag, key, text in INFERENCE_FLAGS:
        parser.add_argument(flag, default=None, help=f"{text} (default: the bundle's seg.inference.{key})")


def inference_overrides(args) -> dict:
    """Parsed flags of `add_inference_arguments` -> {seg.inference key: number or None} for those
    given, each in the range of its config key (src/core/config_ranges.py)."""
    return {key: range_of(f"seg.inference.{key}").parse(flag, getattr(args, key))
            for flag, key, _ in INFERENCE_FLAGS if getattr(args, key) is not None}
