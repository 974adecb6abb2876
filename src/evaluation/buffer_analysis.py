"""What a pseudo-mask buffer holds, measured against ground truth (a diagnostic, never used to train).

Every positive verdict of a run is one entry of the buffer's stream (`src/masks/buffer.py`,
with the iteration that wrote it). Each entry's mask is compared with the room's instances:

    iou               best IoU with one ground-truth instance
    kind              object              IoU >= 0.5 with one instance
                      background          >= 80% of its points are floor / wall (instance 0)
                      several objects     >= 2 instances each hold >= 20% of its points
                      part of an object   the best instance: < 50% of it inside the mask
                      object + background the rest: most of one object, too much else (IoU < 0.5)

Reported over equal bins of the run's iterations (when in training the reward's errors appear)
and for the merged store (what the segmentation branch trains on).
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

from src.core.atomic import write_json, write_text
from src.masks.store import PseudoMaskStore, unpack

KINDS = ("object", "part of an object", "object + background", "several objects", "background")
IOU_EDGES = np.linspace(0.0, 1.0, 11)


def classify_mask(mask: np.ndarray, instance: np.ndarray) -> tuple[float, str]:
    """mask (N,) bool, instance (N,) int (0 = background) -> (best IoU with an instance, kind)."""
    labels = instance[mask]
    n = len(labels)
    if n == 0:
        return 0.0, "background"
    ids, inter = np.unique(labels[labels > 0], return_counts=True)
    if len(ids) == 0:
        return 0.0, "background"
    sizes = np.bincount(instance[instance > 0], minlength=int(ids.max()) + 1)[ids]
    ious = inter / (n + sizes - inter)
    best = int(np.argmax(ious))
    iou = float(ious[best])
    if iou >= 0.5:
        return iou, "object"
    if 1.0 - inter.sum() / n >= 0.8:
        return iou, "background"
    if int((inter >= 0.2 * n).sum()) >= 2:
        return iou, "several objects"
    if inter[best] / sizes[best] < 0.5:
        return iou, "part of an object"
    return iou, "object + background"


def _summary(ious: list[float], kinds: list[str]) -> dict:
    n = len(ious)
    counts = {k: kinds.count(k) for k in KINDS}
    return {"masks": n, "precision": counts["object"] / n if n else float("nan"),
            "median_iou": float(np.median(ious)) if n else float("nan"),
            "kinds": {k: c / n if n else float("nan") for k, c in counts.items()},
            "iou_histogram": np.histogram(ious, IOU_EDGES)[0].tolist()}


def analyse_buffer(root: str | Path, instances: dict[str, np.ndarray], bins: int = 5, min_hits: int = 1) -> dict:
    """The buffer folder `root` (its stream and merged store) against `instances` (scene id -> (N,))
    -> {"stream": summary of all positives, "by_iteration": [summary + "iterations": [lo, hi]], "merged": summary
    of the merged masks found at least `min_hits` times, what training reads}."""
    from src.masks.buffer import PseudoMaskBuffer

    buffer = PseudoMaskBuffer.open(root)
    try:
        entries, scene_ids = buffer.entries(), buffer.scene_ids()
    finally:
        buffer.close()
    rows = []
    for i in range(entries.shape[0]):
        scene = scene_ids[int(entries["scene"][i])]
        if scene in instances:
            mask = unpack(entries["bits"][i : i + 1].numpy(), int(entries["n_points"][i]))[0]
            rows.append((int(entries["iteration"][i]), *classify_mask(mask, instances[scene])))
    out = {"stream": _summary([r[1] for r in rows], [r[2] for r in rows]), "by_iteration": []}
    if rows:
        its = np.array([r[0] for r in rows])
        edges = np.linspace(its.min(), its.max() + 1, bins + 1)
        for lo, hi in zip(edges[:-1], edges[1:]):
            part = [r for r in rows if lo <= r[0] < hi]
            out["by_iteration"].append({"iterations": [int(np.ceil(lo)), int(np.ceil(hi)) - 1],
                                        **_summary([r[1] for r in part], [r[2] for r in part])})
    store = PseudoMaskStore(root, min_hits)
    merged = [classify_mask(m, instances[s]) for s in store.scene_ids() if s in instances for m in store.load(s)[0]]
    out["merged"] = _summary([m[0] for m in merged], [m[1] for m in merged])
    return out


def buffer_instances(data_cfg, seed: int, roots: list[Path], split: str = "train") -> dict[str, np.ndarray]:
    """The ground-truth instances of the split's scenes that any of the buffers at `roots` holds."""
    from src.data.datasets import load_source, scene_sources

    wanted = set()
    for root in roots:
        wanted |= set(PseudoMaskStore(root).scene_ids())
    sources, out = scene_sources(data_cfg, split, seed), {}
    named = [s for s in sources if Path(s).stem in wanted]      # a scene's id is usually its file's stem
    for source in named + [s for s in sources if s not in named]:
        if not wanted - set(out):
            break
        scene = load_source(data_cfg, source, "test")   # a diagnostic against ground truth: the evaluation's labels
        if scene.scene_id in wanted:
            out[scene.scene_id] = scene.instance
    return out


def format_buffer_table(results: dict[str, dict]) -> str:
    """Markdown: one column per buffer (label -> analyse_buffer's result)."""
    labels = list(results)
    lines = ["| | " + " | ".join(labels) + " |", "|---" * (len(labels) + 1) + "|"]

    def row(name, values):
        lines.append(f"| {name} | " + " | ".join(values) + " |")

    for part, title in (("stream", "positives (every positive verdict)"), ("merged", "merged store")):
        row(f"**{title}**", ["" for _ in labels])
        row("masks", [str(results[k][part]["masks"]) for k in labels])
        row("precision (IoU >= 0.5)", [f"{results[k][part]['precision']:.3f}" for k in labels])
        row("median IoU", [f"{results[k][part]['median_iou']:.3f}" for k in labels])
        for kind in KINDS:
            row(f"{kind}", [f"{100 * results[k][part]['kinds'][kind]:.0f}%" for k in labels])
    row("**precision by iterations**", ["" for _ in labels])
    n_bins = max(len(r["by_iteration"]) for r in results.values())
    for b in range(n_bins):
        cells = []
        for k in labels:
            bins = results[k]["by_iteration"]
            if b < len(bins):
                lo, hi = bins[b]["iterations"]
                cells.append(f"{bins[b]['precision']:.3f} of {bins[b]['masks']} (it. {lo}-{hi})")
            else:
                cells.append("")
        row(f"bin {b + 1}", cells)
    return "\n".join(lines)


def plot_buffers(results: dict[str, dict], out: Path) -> Path:
    """PNG: positives' precision over iterations, and their kinds, per buffer."""
    from src.data.render import plt

    fig, axes = plt.subplots(1, 1 + len(results), figsize=(5 * (1 + len(results)), 4), dpi=100)
    ax = axes[0]
    for label, r in results.items():
        mids = [np.mean(b["iterations"]) for b in r["by_iteration"]]
        ax.plot(mids, [b["precision"] for b in r["by_iteration"]], marker="o", label=label)
    ax.set_xlabel("RL iteration (training room)")
    ax.set_ylabel("precision of positives (IoU >= 0.5)")
    ax.set_ylim(0, 1)
    ax.legend()
    for ax, (label, r) in zip(axes[1:], results.items()):
        mids = np.array([np.mean(b["iterations"]) for b in r["by_iteration"]])
        width = (mids[1] - mids[0]) * 0.8 if len(mids) > 1 else 1.0
        bottom = np.zeros(len(mids))
        for kind in KINDS:
            counts = np.array([b["masks"] * b["kinds"][kind] if b["masks"] else 0 for b in r["by_iteration"]])
            ax.bar(mids, counts, width, bottom=bottom, label=kind)
            bottom += counts
        ax.set_title(f"{label}: positives by kind")
        ax.set_xlabel("RL iteration")
        ax.legend(fontsize=7)
    fig.tight_layout()
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out)
    plt.close(fig)
    return out


def write_buffer_analysis(results: dict[str, dict], stem: Path, title: str) -> tuple[Path, Path, Path]:
    """<stem>.md, <stem>.json and <stem>.png."""
    stem = Path(stem)
    write_text(stem.with_suffix(".md"), f"# {title}\n\n{format_buffer_table(results)}\n")
    js = stem.with_suffix(".json")
    write_json(js, results)
    return js, stem.with_suffix(".md"), plot_buffers(results, stem.with_suffix(".png"))
