"""The prior's verdict on crops of labelled real scans (`python -m src.evaluate prior CKPT --scans DIR`).

The crops are built from the scans' instance labels, for evaluation only (nothing here trains):
  object     one whole instance of the evaluated classes (`data.segmentation.eval_class_ids` of data=scans)
  part       the side of a random vertical plane through an instance holding 40-60% of it
  pair       an instance with its nearest neighbour (centres within 1.5 m)
  structure  floor or wall points (NYU40 1, 2) within a vertical cylinder of radius 0.4-0.8 m
Each crop is `n_points` points drawn from it. The verdict AUC ranks the objects' Chamfer against the
non-objects' (`priors.evaluation.verdict_auc`); accept rates use the verdict's δ_c.
"""
from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import torch
from tqdm import tqdm

from priors.evaluation import verdict_auc
from priors.objectness import ObjectnessJudge
from priors.verdict_settings import VerdictSettings, input_scale
from src.core.atomic import write_json, write_text
from src.core.errors import GrabsError
from src.core.seeding import make_rng
from src.data.scannet_ids import SCANNET_INSTANCE_IDS
from src.data.loaders.scans import load_scan, scan_sources

CROP_KINDS = ("object", "part", "pair", "structure")
STRUCTURE_IDS = (1, 2)      # NYU40 wall, floor
MIN_CROP_POINTS = 200


def scene_crops(scene, class_ids, rng: np.random.Generator) -> dict[str, list[np.ndarray]]:
    """{kind: [points (M, 3)]} of one labelled scene (module docstring)."""
    instances = []
    for k in np.unique(scene.instance[scene.instance > 0]):
        sel = scene.instance == k
        if np.bincount(scene.semantic[sel]).argmax() in class_ids and sel.sum() >= MIN_CROP_POINTS:
            instances.append(scene.points[sel])
    crops: dict[str, list[np.ndarray]] = {k: [] for k in CROP_KINDS}
    centres = np.array([o.mean(0) for o in instances]).reshape(-1, 3)
    for i, obj in enumerate(instances):
        crops["object"].append(obj)
        d = rng.normal(size=2)
        t = (obj[:, :2] - obj[:, :2].mean(0)) @ (d / np.linalg.norm(d))
        part = obj[t > np.quantile(t, rng.uniform(0.4, 0.6))]
        if len(part) >= MIN_CROP_POINTS // 2:
            crops["part"].append(part)
        dist = np.linalg.norm(centres[:, :2] - centres[i, :2], axis=1)
        dist[i] = np.inf
        if len(instances) > 1 and dist.min() < 1.5:
            crops["pair"].append(np.concatenate([obj, instances[int(dist.argmin())]]))
    structure = scene.points[np.isin(scene.semantic, STRUCTURE_IDS)]
    for _ in range(len(instances) if len(structure) else 0):
        c = structure[rng.integers(len(structure))]
        sel = np.linalg.norm(structure[:, :2] - c[:2], axis=1) < rng.uniform(0.4, 0.8)
        if sel.sum() >= MIN_CROP_POINTS:
            crops["structure"].append(structure[sel])
    return crops


@torch.no_grad()
def evaluate_prior_on_scans(bundle: dict, scans: str | Path, out_dir: Path, per_kind: int = 40, n_points: int = 1024,
                            scale=None, class_ids=SCANNET_INSTANCE_IDS, seed: int = 0, progress: bool = True) -> dict:
    """The verdict (the bundle's settings; `scale` replaces `prior.objectness.input_scale`) on at most
    `per_kind` crops of each kind -> summary dict, also written as `<out_dir>/prior_scans.{json,md}`."""
    settings = VerdictSettings.from_bundle(bundle)
    if scale is not None:
        settings = dataclasses.replace(settings, input_scale=input_scale(scale))
    judge = ObjectnessJudge(bundle["orientation"], bundle["shape_prior"], settings, bundle["diffusion"])
    rng = make_rng(seed, "prior-scan-crops")
    crops: dict[str, list[np.ndarray]] = {k: [] for k in CROP_KINDS}
    for source in scan_sources(scans).values():
        scene = load_scan(source)
        for kind, found in scene_crops(scene, set(int(c) for c in class_ids), rng).items():
            crops[kind] += found
    if not crops["object"]:
        raise GrabsError(f"{scans}: no labelled instance of the classes {list(class_ids)}: the crops need labelled scans")
    kinds: dict = {}
    bar = tqdm(total=sum(min(per_kind, len(v)) for v in crops.values()), desc="prior/scan crops", disable=not progress)
    for kind, found in crops.items():
        chamfers = []
        for i in rng.permutation(len(found))[:per_kind]:
            pts = found[int(i)]
            pts = pts[rng.choice(len(pts), n_points, replace=len(pts) < n_points)]
            chamfers.append(float(judge(pts, seed=int(i)).chamfer))
            bar.update()
        kinds[kind] = {"n": len(chamfers), "available": len(found), "verdict_chamfers": chamfers,
                       "accept_rate": float(np.mean(np.asarray(chamfers) < settings.chamfer_threshold)) if chamfers else None}
    bar.close()
    non = [c for k in CROP_KINDS[1:] for c in kinds[k]["verdict_chamfers"]]
    summary = {"checkpoint": str(bundle["path"]), "scans": str(scans), "input_scale": settings.input_scale,
               "chamfer_threshold": settings.chamfer_threshold, "n_points": n_points, "kinds": kinds,
               "verdict_auc": verdict_auc(kinds["object"]["verdict_chamfers"], non),
               "objects_accept_rate": kinds["object"]["accept_rate"],
               "non_objects_accept_rate": float(np.mean(np.asarray(non) < settings.chamfer_threshold)) if non else None}
    out_dir.mkdir(parents=True, exist_ok=True)
    write_json(out_dir / "prior_scans.json", summary)
    write_text(out_dir / "prior_scans.md", format_crop_table(summary) + "\n")
    return summary


def format_crop_table(summary: dict) -> str:
    rows = [f"Prior verdict on real-scan crops ({summary['scans']}; input_scale {summary['input_scale']}, "
            f"δ_c {summary['chamfer_threshold']}): AUC {summary['verdict_auc']:.3f}", "",
            "| crop | n | accepted |", "|---|---|---|"]
    rows += [f"| {k} | {v['n']} | {100 * v['accept_rate']:.0f}% |" for k, v in summary["kinds"].items() if v["n"]]
    return "\n".join(rows)
