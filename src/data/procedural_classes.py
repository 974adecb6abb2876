"""Parametric generators for the six synthetic classes, each with structural variants.

Built in metre-like units with x lateral, y depth (the front faces -y) and z up; `PartShape`
then normalises to the canonical frame. Every draw comes from the generator it is given, so an
object is a pure function of its seed.
"""
from __future__ import annotations

import math

import numpy as np

from src.data.part_shape import PartShape
from src.data.primitives import Primitive, box, capsule_between, cylinder_between
from src.data.procedural_furniture import FURNITURE_GENERATORS, choice, four_legs

CATEGORIES = ("chair", "sofa", "telephone", "airplane", "rifle", "cabinet")   # the paper's synthetic classes
# 0 is background; the furniture classes (src/data/procedural_furniture.py) follow the six
CATEGORY_IDS = {name: i + 1 for i, name in enumerate(CATEGORIES + tuple(FURNITURE_GENERATORS))}


def make_chair(rng: np.random.Generator) -> PartShape:
    legs = choice(rng, ("four_legs", "swivel", "sled", "pedestal"))
    back = choice(rng, ("solid", "slatted", "ladder"))
    arms = bool(rng.random() < 0.4)
    w, d = rng.uniform(0.40, 0.60), rng.uniform(0.40, 0.58)
    seat_h, seat_t = rng.uniform(0.38, 0.50), rng.uniform(0.03, 0.08)
    back_h, back_t = rng.uniform(0.30, 0.60), rng.uniform(0.02, 0.06)
    tilt = math.radians(rng.uniform(0.0, 15.0))
    leg_t = rng.uniform(0.025, 0.05)
    parts: list[Primitive] = [box((0, 0, seat_h - seat_t / 2), (w, d, seat_t))]
    base_h = seat_h - seat_t
    if legs == "four_legs":
        parts += four_legs(w, d, base_h, leg_t, round_legs=bool(rng.random() < 0.5))
    elif legs == "swivel":
        col_r = rng.uniform(0.025, 0.04)
        parts.append(cylinder_between((0, 0, 0.06), (0, 0, base_h), col_r))
        n_spokes, spoke_len = int(rng.integers(4, 6)), rng.uniform(0.24, 0.32)
        for k in range(n_spokes):
            a = 2 * math.pi * k / n_spokes + rng.uniform(-0.05, 0.05)
            end = (spoke_len * math.cos(a), spoke_len * math.sin(a), 0.04)
            parts.append(capsule_between((0, 0, 0.06), end, 0.018))
            parts.append(box((end[0], end[1], 0.02), (0.04, 0.04, 0.04), yaw=a))
    elif legs == "sled":
        for sx in (-1, 1):
            x = sx * (w / 2 - leg_t)
            parts.append(capsule_between((x, -d / 2, leg_t / 2), (x, d / 2, leg_t / 2), leg_t / 2))
            parts.append(capsule_between((x, -d / 2 + 0.05, leg_t / 2), (x, -d / 2 + 0.08, base_h), leg_t / 2))
            parts.append(capsule_between((x, d / 2 - 0.05, leg_t / 2), (x, d / 2 - 0.08, base_h), leg_t / 2))
    else:  # pedestal
        parts.append(cylinder_between((0, 0, 0.0), (0, 0, 0.03), rng.uniform(0.18, 0.25)))
        parts.append(cylinder_between((0, 0, 0.03), (0, 0, base_h), rng.uniform(0.04, 0.07)))
    # back: a frame leaning backwards (+y) by `tilt`
    y0, z0 = d / 2 - back_t / 2, seat_h
    cz, cy = z0 + back_h / 2 * math.cos(tilt), y0 + back_h / 2 * math.sin(tilt)
    if back == "solid":
        parts.append(box((0, cy, cz), (w, back_t, back_h), roll=-tilt))
    else:
        top = (0, y0 + back_h * math.sin(tilt), z0 + back_h * math.cos(tilt))
        for sx in (-1, 1):
            x = sx * (w / 2 - 0.02)
            parts.append(box((x, cy, cz), (0.035, back_t, back_h), roll=-tilt))
        parts.append(box((0, top[1], top[2] - 0.04), (w, back_t, 0.08), roll=-tilt))
        n_bars = int(rng.integers(2, 6))
        for k in range(n_bars):
            f = (k + 1) / (n_bars + 1)
            if back == "slatted":
                x = -w / 2 + 0.02 + f * (w - 0.04)
                parts.append(box((x, cy, cz), (0.025, back_t * 0.8, back_h), roll=-tilt))
            else:
                zz = z0 + f * (back_h - 0.08) * math.cos(tilt)
                yy = y0 + f * (back_h - 0.08) * math.sin(tilt)
                parts.append(box((0, yy, zz), (w, back_t * 0.8, 0.03), roll=-tilt))
    if arms:
        arm_h, arm_w = rng.uniform(0.18, 0.26), rng.uniform(0.04, 0.07)
        for sx in (-1, 1):
            x = sx * (w / 2 + arm_w / 2)
            parts.append(box((x, 0.0, seat_h + arm_h), (arm_w, d * 0.9, 0.035)))
            parts.append(box((x, -d * 0.35, seat_h + arm_h / 2 - seat_t / 2), (0.03, 0.03, arm_h + seat_t)))
    return PartShape("chair", parts, variant=f"{legs}/{back}/{'arms' if arms else 'no_arms'}")


def make_sofa(rng: np.random.Generator) -> PartShape:
    layout = choice(rng, ("straight", "straight", "l_shaped"))
    arm_style = choice(rng, ("box", "rounded", "none"))
    legged = bool(rng.random() < 0.5)
    w, d = rng.uniform(1.4, 2.4), rng.uniform(0.75, 1.0)
    base_h, back_h, back_t = rng.uniform(0.25, 0.42), rng.uniform(0.30, 0.50), rng.uniform(0.15, 0.25)
    leg_h = rng.uniform(0.06, 0.14) if legged else 0.0
    parts: list[Primitive] = [box((0, 0, leg_h + base_h / 2), (w, d, base_h))]
    parts.append(box((0, d / 2 - back_t / 2, leg_h + base_h + back_h / 2), (w, back_t, back_h)))
    n_cushions = int(rng.integers(1, 4))
    cush_t = rng.uniform(0.06, 0.12)
    arm_w = rng.uniform(0.12, 0.22) if arm_style != "none" else 0.0
    inner = w - 2 * arm_w
    for k in range(n_cushions):
        cw = inner / n_cushions
        x = -inner / 2 + cw * (k + 0.5)
        parts.append(box((x, -back_t / 2, leg_h + base_h + cush_t / 2), (cw * 0.96, d - back_t, cush_t)))
    if layout == "l_shaped":
        ext = rng.uniform(0.5, 0.9)
        side = choice(rng, (-1, 1))
        parts.append(box((side * (w / 2 - d / 2), -d / 2 - ext / 2, leg_h + base_h / 2), (d, ext, base_h)))
    if arm_style != "none":
        arm_top = leg_h + base_h + rng.uniform(0.12, 0.25)
        for sx in (-1, 1):
            x = sx * (w / 2 - arm_w / 2)
            if arm_style == "box":
                parts.append(box((x, 0, (leg_h + arm_top) / 2), (arm_w, d, arm_top - leg_h)))
            else:
                parts.append(box((x, 0, (leg_h + arm_top - arm_w / 2) / 2), (arm_w, d, arm_top - arm_w / 2 - leg_h)))
                parts.append(cylinder_between((x, -d / 2, arm_top - arm_w / 2), (x, d / 2, arm_top - arm_w / 2), arm_w / 2))
    if legged:
        parts += four_legs(w, d, leg_h, 0.05, inset=0.04, round_legs=True)
    return PartShape("sofa", parts, variant=f"{layout}/{arm_style}_arms/{'legs' if legged else 'plinth'}")


def make_telephone(rng: np.random.Generator) -> PartShape:
    kind = choice(rng, ("desk", "mobile", "cordless"))
    parts: list[Primitive] = []
    if kind == "mobile":
        w, h, t = rng.uniform(0.065, 0.08), rng.uniform(0.13, 0.17), rng.uniform(0.007, 0.011)
        # standing upright, screen facing -y
        parts.append(box((0, 0, h / 2), (w, t, h)))
        parts.append(box((0, -t / 2, h / 2), (w * 0.9, t * 0.3, h * 0.85)))
        if rng.random() < 0.6:
            parts.append(cylinder_between((w * 0.25, t / 2, h * 0.85), (w * 0.25, t / 2 + 0.003, h * 0.85), 0.008))
    elif kind == "desk":
        w, d, bh = rng.uniform(0.18, 0.26), rng.uniform(0.18, 0.24), rng.uniform(0.05, 0.09)
        slope = math.radians(rng.uniform(10, 25))
        parts.append(box((0, 0, bh / 2), (w, d, bh)))
        parts.append(box((0, -d * 0.15, bh + 0.012), (w * 0.9, d * 0.6, 0.025), roll=slope))
        hl = w * rng.uniform(0.85, 1.0)
        hz = bh + rng.uniform(0.03, 0.05)
        parts.append(capsule_between((-hl / 2 + 0.03, d * 0.25, hz), (hl / 2 - 0.03, d * 0.25, hz), 0.018))
        for sx in (-1, 1):
            parts.append(box((sx * (hl / 2 - 0.03), d * 0.25, hz - 0.01), (0.06, 0.05, 0.04)))
        n_keys = int(rng.integers(0, 3)) * 3
        for k in range(n_keys):
            parts.append(box(((k % 3 - 1) * 0.035, -d * 0.2 + (k // 3) * 0.03, bh + 0.03), (0.025, 0.02, 0.01), roll=slope))
    else:  # cordless: a cradle with the handset standing in it
        cw, cd, ch = rng.uniform(0.08, 0.11), rng.uniform(0.08, 0.11), rng.uniform(0.03, 0.05)
        hh, hw = rng.uniform(0.15, 0.2), rng.uniform(0.045, 0.055)
        lean = math.radians(rng.uniform(5, 20))
        parts.append(box((0, 0, ch / 2), (cw, cd, ch)))
        parts.append(box((0, hh / 2 * math.sin(lean), ch + hh / 2 * math.cos(lean) - 0.02), (hw, 0.025, hh), roll=-lean))
        if rng.random() < 0.5:
            parts.append(cylinder_between((hw * 0.3, 0.01, ch + hh * 0.9), (hw * 0.3, 0.01 + 0.04 * math.sin(lean), ch + hh * 1.1), 0.005))
    return PartShape("telephone", parts, variant=kind)


def make_airplane(rng: np.random.Generator) -> PartShape:
    kind = choice(rng, ("jet", "propeller", "fighter"))
    length = rng.uniform(1.0, 1.4)
    radius = length * rng.uniform(0.04, 0.07)
    parts: list[Primitive] = [capsule_between((0, -length / 2, 0), (0, length / 2, 0), radius)]
    sweep = {"jet": rng.uniform(20, 35), "propeller": rng.uniform(-3, 5), "fighter": rng.uniform(40, 55)}[kind]
    span = length * ({"jet": rng.uniform(0.9, 1.2), "propeller": rng.uniform(1.0, 1.4), "fighter": rng.uniform(0.55, 0.75)}[kind])
    chord = length * ({"jet": rng.uniform(0.12, 0.18), "propeller": rng.uniform(0.10, 0.14), "fighter": rng.uniform(0.3, 0.4)}[kind])
    dihedral = math.radians(rng.uniform(0, 7))
    wing_y = rng.uniform(-0.05, 0.1) * length
    wing_z = choice(rng, (-0.6, 0.0, 0.6)) * radius
    wing_t = radius * 0.25
    for sx in (-1, 1):
        yaw = sx * math.radians(sweep)
        cx = sx * span / 4
        cy = wing_y + abs(math.tan(math.radians(sweep))) * span / 4
        parts.append(box((cx, cy, wing_z + span / 4 * math.sin(dihedral)), (span / 2, chord, wing_t), yaw=yaw, pitch=-sx * dihedral))
        # horizontal stabiliser
        parts.append(box((sx * span * 0.12, length * 0.42, 0), (span * 0.22, chord * 0.55, wing_t), yaw=yaw))
    fin_h = length * rng.uniform(0.12, 0.2)
    parts.append(box((0, length * 0.42, radius + fin_h / 2 - 0.01), (wing_t, chord * 0.8, fin_h), roll=math.radians(-20)))
    if kind == "jet":
        n_eng = choice(rng, (2, 4))
        for k in range(n_eng // 2):
            off = span * (0.18 + 0.14 * k)
            for sx in (-1, 1):
                ey = wing_y + abs(math.tan(math.radians(sweep))) * off - chord * 0.4
                parts.append(cylinder_between((sx * off, ey - 0.08, wing_z - radius * 0.9), (sx * off, ey + 0.08, wing_z - radius * 0.9), radius * 0.45))
    elif kind == "propeller":
        parts.append(cylinder_between((0, -length / 2 - radius - 0.02, 0), (0, -length / 2 - radius, 0), radius * 0.3))
        parts.append(box((0, -length / 2 - radius - 0.02, 0), (radius * 4, 0.01, radius * 0.5), pitch=rng.uniform(0, math.pi)))
    return PartShape("airplane", parts, variant=kind)


def make_rifle(rng: np.random.Generator) -> PartShape:
    kind = choice(rng, ("sniper", "assault", "shotgun"))
    # the muzzle points to -y; dimensions relative to a 1 m gun
    barrel = rng.uniform(0.35, 0.55) if kind != "assault" else rng.uniform(0.25, 0.35)
    br = rng.uniform(0.01, 0.018)
    rec_l, rec_h = rng.uniform(0.2, 0.3), rng.uniform(0.05, 0.08)
    stock_l = rng.uniform(0.22, 0.32)
    parts: list[Primitive] = [box((0, 0, 0), (0.04, rec_l, rec_h))]
    parts.append(cylinder_between((0, -rec_l / 2 - barrel, rec_h * 0.2), (0, -rec_l / 2, rec_h * 0.2), br))
    drop = math.radians(rng.uniform(0, 12))
    parts.append(box((0, rec_l / 2 + stock_l / 2, -stock_l / 2 * math.sin(drop) - 0.01), (0.035, stock_l, rec_h * rng.uniform(1.1, 1.6)), roll=-drop))
    grip = math.radians(rng.uniform(15, 30))
    parts.append(box((0, rec_l * 0.3, -rec_h / 2 - 0.045), (0.03, 0.035, 0.1), roll=-grip))
    if kind == "sniper":
        sr = rng.uniform(0.018, 0.025)
        parts.append(cylinder_between((0, -rec_l * 0.5, rec_h / 2 + sr + 0.01), (0, rec_l * 0.5, rec_h / 2 + sr + 0.01), sr))
        parts.append(box((0, 0, rec_h / 2 + 0.006), (0.015, 0.05, 0.012)))
        if rng.random() < 0.5:  # bipod
            for sx in (-1, 1):
                parts.append(capsule_between((0, -rec_l / 2 - barrel * 0.7, 0), (sx * 0.05, -rec_l / 2 - barrel * 0.75, -0.15), 0.006))
    elif kind == "assault":
        curve = math.radians(rng.uniform(0, 20))
        parts.append(box((0, -rec_l * 0.15, -rec_h / 2 - 0.06), (0.025, 0.045, 0.13), roll=curve))
        parts.append(box((0, -rec_l / 2 - barrel * 0.35, rec_h * 0.1), (0.045, barrel * 0.7, rec_h * 0.7)))
        if rng.random() < 0.6:  # carry handle
            parts.append(box((0, 0, rec_h / 2 + 0.02), (0.02, rec_l * 0.6, 0.015)))
    else:  # shotgun: pump under the barrel
        parts.append(cylinder_between((0, -rec_l / 2 - barrel * 0.9, rec_h * 0.2 - 2.2 * br), (0, -rec_l / 2, rec_h * 0.2 - 2.2 * br), br))
        parts.append(box((0, -rec_l / 2 - barrel * 0.45, rec_h * 0.2 - 2.2 * br), (0.035, barrel * 0.3, 0.035)))
    return PartShape("rifle", parts, variant=kind)


def make_cabinet(rng: np.random.Generator) -> PartShape:
    front = choice(rng, ("doors", "drawers", "open_shelves", "mixed"))
    legged = bool(rng.random() < 0.35)
    w, d, h = rng.uniform(0.4, 1.2), rng.uniform(0.3, 0.6), rng.uniform(0.5, 1.8)
    leg_h = rng.uniform(0.05, 0.15) if legged else 0.0
    t = rng.uniform(0.015, 0.03)
    z0 = leg_h
    parts: list[Primitive] = []
    if front == "open_shelves":
        for sx in (-1, 1):
            parts.append(box((sx * (w / 2 - t / 2), 0, z0 + h / 2), (t, d, h)))
        parts.append(box((0, d / 2 - t / 2, z0 + h / 2), (w, t, h)))
        n_shelves = int(rng.integers(2, 6))
        for k in range(n_shelves + 1):
            parts.append(box((0, 0, z0 + t / 2 + k * (h - t) / n_shelves), (w, d, t)))
    else:
        parts.append(box((0, 0, z0 + h / 2), (w, d, h)))
        rows = int(rng.integers(2, 5)) if front in ("drawers", "mixed") else 1
        n_doors = int(rng.integers(1, 3)) if front in ("doors", "mixed") else 0
        door_h = h * (0.6 if front == "mixed" else 1.0) if n_doors else 0.0
        for k in range(n_doors):
            dw = w / n_doors
            x = -w / 2 + dw * (k + 0.5)
            parts.append(box((x, -d / 2 - 0.006, z0 + door_h / 2), (dw * 0.95, 0.012, door_h * 0.97)))
            hx = x + (dw * 0.35 if k % 2 == 0 else -dw * 0.35)
            parts.append(cylinder_between((hx, -d / 2 - 0.012, z0 + door_h * 0.55), (hx, -d / 2 - 0.035, z0 + door_h * 0.55), 0.01))
        if front in ("drawers", "mixed"):
            rest = h - door_h
            for k in range(rows):
                rh = rest / rows
                zc = z0 + door_h + rh * (k + 0.5)
                parts.append(box((0, -d / 2 - 0.006, zc), (w * 0.95, 0.012, rh * 0.92)))
                parts.append(box((0, -d / 2 - 0.02, zc), (min(0.15, w * 0.3), 0.02, 0.015)))
    if legged:
        parts += four_legs(w, d, leg_h, 0.04, inset=0.02)
    return PartShape("cabinet", parts, variant=f"{front}/{'legs' if legged else 'plinth'}")


GENERATORS = {
    "chair": make_chair,
    "sofa": make_sofa,
    "telephone": make_telephone,
    "airplane": make_airplane,
    "rifle": make_rifle,
    "cabinet": make_cabinet,
    **FURNITURE_GENERATORS,
}
