"""Parametric generators for indoor furniture that real scans hold beside chairs and sofas: tables,
desks, beds and bookshelves, each with structural variants (our option: `data.categories` may name
them beside the paper's six synthetic classes).

Built as `src/data/procedural_classes.py` builds its classes: metres, x lateral, y depth (the front
faces -y), z up, a union of primitives that `PartShape` normalises; every draw from the given generator.
"""
from __future__ import annotations

import numpy as np

from src.data.part_shape import PartShape
from src.data.primitives import Primitive, box, cylinder_between


def choice(rng: np.random.Generator, options):
    """One of `options`, drawn from `rng` (every class generator draws its variants so)."""
    return options[int(rng.integers(len(options)))]


def four_legs(w: float, d: float, h: float, t: float, inset: float = 0.02, round_legs: bool = False) -> list[Primitive]:
    """Four legs (h tall, t thick) under a w x d top, `inset` from its edges."""
    parts = []
    for sx in (-1, 1):
        for sy in (-1, 1):
            x, y = sx * (w / 2 - inset - t / 2), sy * (d / 2 - inset - t / 2)
            parts.append(cylinder_between((x, y, 0.0), (x, y, h), t / 2) if round_legs else box((x, y, h / 2), (t, t, h)))
    return parts


def make_table(rng: np.random.Generator) -> PartShape:
    base = choice(rng, ("four_legs", "pedestal", "trestle"))
    top = "round" if base == "pedestal" and rng.random() < 0.6 else "rectangular"
    w = rng.uniform(0.7, 2.0)
    d = w if top == "round" else rng.uniform(0.6, min(1.1, w))
    h, t = rng.uniform(0.68, 0.78), rng.uniform(0.025, 0.05)
    if top == "round":
        parts: list[Primitive] = [cylinder_between((0, 0, h - t), (0, 0, h), w / 2)]
    else:
        parts = [box((0, 0, h - t / 2), (w, d, t))]
    if base == "four_legs":
        parts += four_legs(w, d, h - t, rng.uniform(0.04, 0.07), rng.uniform(0.03, 0.1), bool(rng.random() < 0.4))
        if rng.random() < 0.5:    # an apron under the top
            parts.append(box((0, 0, h - t - 0.05), (w * 0.9, d * 0.9, 0.1)))
    elif base == "pedestal":
        parts.append(cylinder_between((0, 0, 0.0), (0, 0, h - t), rng.uniform(0.05, 0.09)))
        parts.append(cylinder_between((0, 0, 0.0), (0, 0, 0.04), rng.uniform(0.25, 0.35) * min(w, 1.0)))
    else:  # trestle: two end frames joined by a stretcher
        for sx in (-1, 1):
            x = sx * (w / 2 - 0.12)
            parts.append(box((x, 0, (h - t) / 2), (0.06, 0.08, h - t)))
            parts.append(box((x, 0, 0.03), (0.08, d * 0.85, 0.06)))
        parts.append(box((0, 0, 0.25), (w - 0.24, 0.05, 0.05)))
    return PartShape("table", parts, variant=f"{base}/{top}")


def make_desk(rng: np.random.Generator) -> PartShape:
    drawers = choice(rng, ("left", "right", "both", "none"))
    panel = bool(rng.random() < 0.5)   # a modesty panel at the back
    w, d = rng.uniform(1.0, 1.8), rng.uniform(0.55, 0.8)
    h, t = rng.uniform(0.72, 0.78), rng.uniform(0.025, 0.04)
    parts: list[Primitive] = [box((0, 0, h - t / 2), (w, d, t))]
    unit_w = rng.uniform(0.35, 0.5)
    sides = {"left": (-1,), "right": (1,), "both": (-1, 1), "none": ()}[drawers]
    for sx in (-1, 1):
        x = sx * (w / 2 - unit_w / 2)
        if sx in sides:
            parts.append(box((x, 0, (h - t) / 2), (unit_w, d * 0.95, h - t)))
            n = int(rng.integers(2, 5))
            for k in range(n):
                zc = (h - t) * (k + 0.5) / n
                parts.append(box((x, -d * 0.475 - 0.006, zc), (unit_w * 0.9, 0.012, (h - t) / n * 0.9)))
        else:
            parts.append(box((sx * (w / 2 - 0.02), 0, (h - t) / 2), (0.04, d * 0.95, h - t)))
    if panel:
        parts.append(box((0, d / 2 - 0.03, h * 0.6), (w * 0.95, 0.02, h * 0.5)))
    return PartShape("desk", parts, variant=f"{drawers}_drawers/{'panel' if panel else 'open'}")


def make_bed(rng: np.random.Generator) -> PartShape:
    frame = choice(rng, ("platform", "legs"))
    head = choice(rng, ("headboard", "headboard_footboard", "none"))
    w, length = rng.uniform(0.9, 1.9), rng.uniform(1.9, 2.2)
    leg_h = rng.uniform(0.1, 0.25) if frame == "legs" else 0.0
    base_h, mattress = rng.uniform(0.15, 0.3), rng.uniform(0.15, 0.3)
    parts: list[Primitive] = [box((0, 0, leg_h + base_h / 2), (w, length, base_h))]
    top = leg_h + base_h + mattress
    parts.append(box((0, 0, leg_h + base_h + mattress / 2), (w * 0.97, length * 0.97, mattress)))
    if frame == "legs":
        parts += four_legs(w, length, leg_h, 0.06, 0.02)
    if head != "none":
        parts.append(box((0, length / 2 + 0.03, (top + rng.uniform(0.3, 0.6)) / 2), (w, 0.06, top + rng.uniform(0.3, 0.6))))
    if head == "headboard_footboard":
        fh = top + rng.uniform(0.0, 0.2)
        parts.append(box((0, -length / 2 - 0.03, fh / 2), (w, 0.06, fh)))
    for k in range(int(rng.integers(1, 3))):     # pillows at the head
        n = 1 if w < 1.2 else 2
        x = 0.0 if n == 1 else (-w / 4 if k == 0 else w / 4)
        parts.append(box((x, length / 2 - 0.3, top + 0.06), (min(0.6, w / n * 0.8), 0.4, 0.12)))
    return PartShape("bed", parts, variant=f"{frame}/{head}")


def make_bookshelf(rng: np.random.Generator) -> PartShape:
    back = bool(rng.random() < 0.7)
    filled = choice(rng, ("empty", "books", "books"))
    w, d, h = rng.uniform(0.5, 1.4), rng.uniform(0.25, 0.4), rng.uniform(0.8, 2.1)
    t = rng.uniform(0.015, 0.03)
    parts: list[Primitive] = [box((sx * (w / 2 - t / 2), 0, h / 2), (t, d, h)) for sx in (-1, 1)]
    if back:
        parts.append(box((0, d / 2 - t / 2, h / 2), (w, t, h)))
    n = int(rng.integers(3, 7))
    gap = (h - t) / n
    for k in range(n + 1):
        z = t / 2 + k * gap
        parts.append(box((0, 0, z), (w - 2 * t, d, t)))
        if filled == "books" and k < n:   # runs of books standing on the shelf, a gap left somewhere
            x, end = -w / 2 + t, w / 2 - t - rng.uniform(0.0, 0.3) * w
            while x < end - 0.05:
                bw = min(end - x, rng.uniform(0.08, 0.25))
                bh = min(gap - t, rng.uniform(0.15, 0.3))
                parts.append(box((x + bw / 2, 0.0, z + t / 2 + bh / 2), (bw, d * rng.uniform(0.6, 0.9), bh)))
                x += bw + rng.uniform(0.0, 0.03)
    return PartShape("bookshelf", parts, variant=f"{'back' if back else 'open_back'}/{filled}")


FURNITURE_GENERATORS = {"table": make_table, "desk": make_desk, "bed": make_bed, "bookshelf": make_bookshelf}
