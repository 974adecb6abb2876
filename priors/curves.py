"""Learning curves on the Stage-1 target: the `validation.csv` of prior runs against training time.

`python -m src.evaluate curves RUN [RUN ...] --out FILE.png` draws, per run, the verdict AUC and
the accept rates of objects and non-objects on the validation set against training hours (and,
where the runs logged them, the yaw error up to symmetry and f_G's near-surface SDF sign error;
each stage on its own clock), and writes the same numbers as JSON
beside the picture.
"""
from __future__ import annotations

import csv
from pathlib import Path

from src.core.atomic import write_json
from src.core.errors import GrabsError

PANELS = (("verdict_auc", "verdict AUC"), ("objects_accept_rate", "objects accepted"),
          ("non_objects_accept_rate", "non-objects accepted"), ("median_of_class_median_yaw_deg", "median yaw error (°)"))
OPTIONAL_PANELS = (("median_of_class_median_yaw_symmetric_deg", "median yaw error up to symmetry (°)"),
                   ("sdf_near_sign_error", "near-surface SDF sign error"))  # drawn when a run logged them


def _by_stage(rows: list[dict]) -> dict[str, list[dict]]:
    """Rows grouped by stage, in order: each stage has its own training clock."""
    out: dict[str, list[dict]] = {}
    for r in rows:
        out.setdefault(str(r.get("stage", "")), []).append(r)
    return out


def read_curve(run: Path) -> list[dict]:
    """Rows of `<run>/validation.csv` as floats (step, train_seconds and the verdict's numbers)."""
    path = Path(run) / "validation.csv"
    if not path.exists():
        raise GrabsError(f"{path} does not exist: train with prior.validation.every > 0 to log the curve")
    with open(path, newline="") as fh:
        # an empty cell: a number that row's stage (or an older version of the code) did not log
        rows = [{k: (v if k == "stage" else float(v)) for k, v in r.items() if v not in ("", None)}
                for r in csv.DictReader(fh)]
    if not rows:
        raise GrabsError(f"{path} holds no row yet")
    return rows


def plot_curves(runs: list[Path], out: Path, labels: list[str] | None = None, offsets_hours: list[float] | None = None) -> Path:
    """One line per run in each panel of PANELS against training hours (plus `offsets_hours`, the
    training that came before a run's first row, e.g. the prior a fine-tune started from).
    Writes `out` (PNG) and `out` with suffix .json."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    labels = labels or [Path(r).name for r in runs]
    offsets_hours = offsets_hours or [0.0] * len(runs)
    if not len(labels) == len(offsets_hours) == len(runs):
        raise GrabsError("give one label and one offset per run")
    curves = {label: read_curve(r) for label, r in zip(labels, runs)}
    panels = PANELS + tuple(p for p in OPTIONAL_PANELS if any(p[0] in r for rows in curves.values() for r in rows))
    fig, axes = plt.subplots(1, len(panels), figsize=(4.2 * len(panels), 3.4))
    for (key, title), ax in zip(panels, axes):
        for (label, rows), offset in zip(curves.items(), offsets_hours):
            stages = _by_stage(rows)
            for stage, part in stages.items():
                part = [r for r in part if key in r]
                if part:
                    ax.plot([offset + r["train_seconds"] / 3600 for r in part], [r[key] for r in part], marker=".",
                            label=label if len(stages) == 1 else f"{label} ({stage})")
        ax.set_title(title)
        ax.set_xlabel("training hours (wall)")
        ax.grid(alpha=0.3)
    for ax in axes:
        if ax.lines:
            ax.legend(fontsize=7)
    fig.tight_layout()
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=110)
    plt.close(fig)
    write_json(out.with_suffix(".json"), {"runs": {label: {"path": str(r), "offset_hours": o, "rows": curves[label]}
                                                   for label, r, o in zip(labels, runs, offsets_hours)}})
    return out
