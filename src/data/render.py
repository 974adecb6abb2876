"""Headless pictures (matplotlib, Agg backend): rooms coloured by instance, object galleries."""
from __future__ import annotations

import os
from pathlib import Path
from typing import Sequence

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from src.data.palette import instance_colors  # noqa: E402


def _set_equal(ax, points: np.ndarray) -> None:
    lo, hi = points.min(axis=0), points.max(axis=0)
    centre, half = (lo + hi) / 2, (hi - lo).max() / 2
    ax.set_xlim(centre[0] - half, centre[0] + half)
    ax.set_ylim(centre[1] - half, centre[1] + half)
    ax.set_zlim(centre[2] - half, centre[2] + half)
    ax.set_box_aspect((1, 1, 1))


def render_scene(points: np.ndarray, instance: np.ndarray, out: str | os.PathLike, title: str = "",
                 point_size: float = 1.0) -> Path:
    """Save a two-panel PNG (perspective and top view) of a scene coloured by instance."""
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    colors = instance_colors(instance)
    fig = plt.figure(figsize=(12, 6), dpi=110)
    ax = fig.add_subplot(1, 2, 1, projection="3d")
    bg = np.asarray(instance) <= 0  # background faint, so walls do not hide the objects
    ax.scatter(*points[bg].T, color=(0.5, 0.5, 0.5), s=point_size * 0.6, alpha=0.35, linewidths=0)
    ax.scatter(*points[~bg].T, c=colors[~bg], s=point_size * 1.5, linewidths=0)
    _set_equal(ax, points)
    ax.view_init(elev=35, azim=-60)
    ax.set_axis_off()
    ax2 = fig.add_subplot(1, 2, 2)
    order = np.argsort(points[:, 2])  # draw high points last so objects sit above the floor
    ax2.scatter(points[order, 0], points[order, 1], c=colors[order], s=point_size, linewidths=0)
    ax2.set_aspect("equal")
    ax2.set_title("top view")
    n_inst = len(np.unique(instance[instance > 0]))
    fig.suptitle(title or f"{len(points)} points, {n_inst} instances")
    fig.tight_layout()
    fig.savefig(out)
    plt.close(fig)
    return out


def render_gallery(clouds: Sequence[np.ndarray], titles: Sequence[str], out: str | os.PathLike,
                   columns: int = 6, point_size: float = 1.5) -> Path:
    """Save a grid of point clouds (each (M, 3)), one titled panel each."""
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    rows = max(1, int(np.ceil(len(clouds) / columns)))
    fig = plt.figure(figsize=(2.6 * columns, 2.6 * rows), dpi=100)
    for i, (pts, title) in enumerate(zip(clouds, titles)):
        ax = fig.add_subplot(rows, columns, i + 1, projection="3d")
        ax.scatter(pts[:, 0], pts[:, 1], pts[:, 2], c=pts[:, 2], cmap="viridis", s=point_size, linewidths=0)
        _set_equal(ax, pts)
        ax.view_init(elev=25, azim=-70)
        ax.set_axis_off()
        ax.set_title(title, fontsize=8)
    fig.tight_layout()
    fig.savefig(out)
    plt.close(fig)
    return out


def render_comparison(points: np.ndarray, panels: Sequence[tuple[str, np.ndarray]], out: str | os.PathLike,
                      title: str = "", point_size: float = 1.0) -> Path:
    """Save top views of one scene side by side, one per (name, instance ids (N,)) panel,
    e.g. ground truth beside a prediction."""
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig = plt.figure(figsize=(5.5 * len(panels), 5.5), dpi=110)
    order = np.argsort(points[:, 2])
    for i, (name, instance) in enumerate(panels):
        ax = fig.add_subplot(1, len(panels), i + 1)
        colors = instance_colors(instance)
        ax.scatter(points[order, 0], points[order, 1], c=colors[order], s=point_size, linewidths=0)
        ax.set_aspect("equal")
        ax.set_axis_off()
        n = len(np.unique(instance[instance > 0]))
        ax.set_title(name if name == "input" else f"{name} ({n} instances)")   # the input panel is unlabelled
    if title:
        fig.suptitle(title)
    fig.tight_layout()
    fig.savefig(out)
    plt.close(fig)
    return out
