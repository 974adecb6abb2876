"""The checks of `python -m src.evaluate`'s flags, made before any work (light: no torch import).

Counts and sizes take the kinds of `src/core/config_ranges.py`, so a flag out of range reads like
a config value out of range; outputs are checked by `src/core/paths.py`.
"""
from __future__ import annotations

from pathlib import Path

from src.core.config_ranges import COUNT, NON_NEGATIVE_COUNT
from src.core.errors import GrabsError
from src.core.paths import output_file, output_folder, output_stem

SPLITS = ("train", "val", "test")
# flag -> (argparse attribute, its range)
COUNTS = {"--limit": ("limit", COUNT.or_null()), "--min-points": ("min_points", NON_NEGATIVE_COUNT),
          "--objects-per-class": ("objects_per_class", COUNT.or_null()),
          "--non-objects-per-kind": ("non_objects_per_kind", COUNT.or_null()), "--bins": ("bins", COUNT)}


def check_arguments(args) -> None:
    """A GrabsError for the first flag of `args` (a parsed `src.evaluate` command) out of its range."""
    for flag, (attr, kind) in COUNTS.items():
        if hasattr(args, attr):
            kind.check(flag, getattr(args, attr))
    split = getattr(args, "split", None)
    if split is not None and split not in SPLITS:
        raise GrabsError(f"--split {split}: unknown split; valid: {', '.join(SPLITS)}")
    out = getattr(args, "out", None)
    if out is None and args.what == "seg" and getattr(args, "pred", None) is not None:
        out = Path(args.pred) / "seg_eval"             # its default: beside the predictions
    if out is None:
        return
    if args.what == "prior":
        output_folder(out)
    elif args.what == "curves":                       # the PNG and its numbers beside it
        output_file(out)
        output_file(Path(out).with_suffix(".json"))
    else:
        output_stem(out, (".md", ".json", ".png") if args.what == "buffer" else (".md", ".csv", ".json"))
