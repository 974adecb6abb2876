"""Interactive 3D views (plotly offline HTML) of scenes coloured by instance, and an index page of them.

Each page is a standalone HTML file that shows one 3D panel per instance labelling (e.g. ground truth
beside a prediction): drag rotates, scroll zooms, right-drag pans, and the cameras of the panels
move together. Each instance is one legend entry (id, score, point count; a click hides it), and
hovering a point shows the same. The JavaScript is a single `plotly.min.js` written once beside the
pages, so a page opens with no network. A page shows at most MAX_POINTS points per panel: the same
fixed random subsample of the scene in every panel, stated on the page.
"""
from __future__ import annotations

import html
import os
from pathlib import Path
from typing import Sequence

import numpy as np
import plotly.graph_objects as go
from plotly.offline import get_plotlyjs
from plotly.subplots import make_subplots

from src.core.atomic import write_text
from src.core.errors import GrabsError
from src.data.palette import instance_colors

MAX_POINTS = 60_000
PLOTLY_JS = "plotly.min.js"
AP_COLUMNS = ("AP", "AP50", "AP25")

# Runs before plotly: a script error anywhere on the page is recorded on <body data-errors>.
_ERROR_HOOK = ("<script>window.addEventListener('error', function (e) {"
               " document.body.dataset.errors = (document.body.dataset.errors || '') + e.message + ';'; });</script>")

# Runs once plotly has drawn the figure: the panels' cameras follow each other, and <body data-viewer>
# says the page is drawn.
_POST_SCRIPT = """
var gd = document.getElementById('{plot_id}');
var scenes = Object.keys(gd._fullLayout).filter(function (k) { return /^scene\\d*$/.test(k); });
var syncing = false;
gd.on('plotly_relayout', function (ev) {
  if (syncing) return;
  var moved = scenes.find(function (s) { return ev[s + '.camera']; });
  if (!moved) return;
  var update = {};
  scenes.forEach(function (s) { if (s !== moved) update[s + '.camera'] = ev[moved + '.camera']; });
  syncing = true;
  Plotly.relayout(gd, update).then(function () { syncing = false; });
});
document.body.dataset.viewer = 'ready';
"""

_PAGE = """<!DOCTYPE html>
<html><head><meta charset="utf-8"><title>{title}</title>{error_hook}
<style>body {{ font-family: sans-serif; margin: 0.6em; }} p {{ margin: 0.2em 0; color: #444; font-size: 90%; }}
table {{ border-collapse: collapse; }} td, th {{ padding: 0.2em 0.8em; border-bottom: 1px solid #ddd; text-align: right; }}
td:first-child, th:first-child {{ text-align: left; }}</style></head>
<body><h3>{title}</h3>{body}</body></html>
"""


def subsample(n: int, limit: int = MAX_POINTS) -> np.ndarray:
    """Indices (sorted) of at most `limit` of `n` points: all of them, or a fixed random subset."""
    if n <= limit:
        return np.arange(n)
    return np.sort(np.random.default_rng(0).choice(n, limit, replace=False))


def _panel_traces(points: np.ndarray, ids: np.ndarray, scores: np.ndarray | None, keep: np.ndarray,
                  name: str, legend: str) -> list[go.Scatter3d]:
    """One grey trace of the unlabelled points, then one trace per instance id > 0 (counts over all points)."""
    def trace(sel: np.ndarray, label: str, hover: str, color, size: float) -> go.Scatter3d:
        xyz = points[keep[sel]].astype(np.float32)
        return go.Scatter3d(x=xyz[:, 0], y=xyz[:, 1], z=xyz[:, 2], mode="markers", name=label,
                            marker=dict(size=size, color=color), hovertemplate=hover + "<extra></extra>",
                            legend=legend)

    shown, counts = ids[keep], np.bincount(np.maximum(ids, 0))
    traces = [trace(np.flatnonzero(shown <= 0), "unassigned", f"{name}: unassigned", "rgb(190,190,190)", 1.2)]
    for i in np.unique(ids[ids > 0]):
        sel = np.flatnonzero(shown == i)
        if len(sel) == 0:
            continue
        count = int(counts[i])
        score = "" if scores is None or i > len(scores) else f" · score {float(scores[i - 1]):.3f}"
        rgb = tuple(int(round(255 * c)) for c in instance_colors(np.array([i]))[0])
        traces.append(trace(sel, f"{i}{score} · {count} pts", f"{name} instance {i}{score}<br>{count} points",
                            f"rgb{rgb}", 2.0))
    return traces


def write_view(points: np.ndarray, panels: Sequence[tuple], out: str | os.PathLike, title: str = "") -> Path:
    """Write the interactive page `out` (.html) of a scene, points (N, 3), with one 3D panel per
    (name, instance ids (N,)) or (name, instance ids (N,), scores (K,)) in `panels`; with scores, instance
    id i is mask i - 1 (src/evaluation/prediction_outputs.py: masks_to_instance). Writes plotly.min.js beside it once."""
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    points = np.asarray(points)
    if points.ndim != 2 or points.shape[1] != 3 or not panels:
        raise GrabsError(f"{out}: a view needs points (N, 3) and at least one panel, got {points.shape}, {len(panels)}")
    for name, ids, *_ in panels:
        if np.shape(ids) != (len(points),):
            raise GrabsError(f"{out}: panel {name!r} has instance ids of shape {np.shape(ids)} for {len(points)} points")
    keep = subsample(len(points))
    fig = make_subplots(rows=1, cols=len(panels), specs=[[{"type": "scene"}] * len(panels)],
                        subplot_titles=[f"{p[0]} ({len(np.unique(p[1][p[1] > 0]))} instances)" for p in panels],
                        horizontal_spacing=0.02)
    for col, (name, ids, *scores) in enumerate(panels, start=1):
        legend = "legend" if col == 1 else f"legend{col}"
        for trace in _panel_traces(points, np.asarray(ids), scores[0] if scores else None, keep, name, legend):
            fig.add_trace(trace, row=1, col=col)
        x = (col - 1) / len(panels)
        fig.update_layout({legend: dict(x=x, y=1, xanchor="left", title_text=name, bgcolor="rgba(255,255,255,0.6)",
                                        itemsizing="constant")})
    axis = dict(visible=False)
    fig.update_scenes(aspectmode="data", xaxis=axis, yaxis=axis, zaxis=axis, camera_eye=dict(x=1.2, y=-1.6, z=1.3))
    fig.update_layout(margin=dict(l=0, r=0, t=30, b=0), paper_bgcolor="white", modebar_orientation="v")
    shown = f"all {len(points):,} points" if len(keep) == len(points) else \
        f"{len(keep):,} of {len(points):,} points (a fixed random subsample; counts are over all points)"
    body = (f"<p>Showing {shown}. Drag to rotate, scroll to zoom, right-drag to pan; hover a point or read the "
            "legend for an instance's id, score and points; click a legend entry to hide it.</p>"
            + fig.to_html(full_html=False, include_plotlyjs="directory", post_script=_POST_SCRIPT, default_height="80vh",
                          config={"displaylogo": False, "responsive": True}))
    _write_plotly_js(out.parent)
    write_text(out, _PAGE.format(title=html.escape(title or out.stem), error_hook=_ERROR_HOOK, body=body))
    return out


def write_index(out_dir: str | os.PathLike, rows: Sequence[dict]) -> Path:
    """Write `out_dir/index.html`: one row per scene, each a dict with `scene` (its page is
    `<scene>.html` beside), `points`, `masks` (predicted) and, for labelled scenes, AP_COLUMNS (fractions)."""
    out = Path(out_dir) / "index.html"
    labelled = any(r.get("AP50") is not None for r in rows)
    cols = ("points", "masks") + (AP_COLUMNS if labelled else ())
    cell = lambda r, c: "" if r.get(c) is None or not np.isfinite(r[c]) else (f"{100 * r[c]:.1f}" if c in AP_COLUMNS else f"{r[c]:,}")  # noqa: E731
    lines = ["<tr><th>scene</th>" + "".join(f"<th>{c}</th>" for c in cols) + "</tr>"]
    for r in rows:
        sid = html.escape(str(r["scene"]))
        lines.append(f'<tr><td><a href="{sid}.html">{sid}</a></td>' + "".join(f"<td>{cell(r, c)}</td>" for c in cols)
                     + "</tr>")
    note = ("<p>AP in %, per scene, class-agnostic (src/evaluation/metrics.py, ground-truth instances of at "
            "least 100 points); blank where a scene has no labels. `python -m src.evaluate seg` gives the AP "
            "pooled over scenes.</p>") if labelled else ""
    write_text(out, _PAGE.format(title=f"{len(rows)} segmented scene(s)", error_hook="",
                                 body=note + "<table>" + "\n".join(lines) + "</table>"))
    return out


def _write_plotly_js(folder: Path) -> None:
    """plotly.js beside the pages, unless the same copy is already there (a copy of another size is replaced)."""
    js = get_plotlyjs()
    target = folder / PLOTLY_JS
    if not target.is_file() or target.stat().st_size != len(js.encode()):
        write_text(target, js)
