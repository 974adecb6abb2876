"""Evaluate a trained prior bundle on held-out test objects (`python -m src.evaluate prior CKPT`).

Per class: median and 90th-percentile yaw error of f_R on rotated, cluttered inputs; two-sided
Chamfer of reconstructions (inputs in the true canonical pose) from full surfaces and from
cluttered inputs; and the objectness verdict's acceptance rate. For non-objects (floor/wall,
two objects, half an object, a mixed scene crop): the verdict's acceptance rate. The verdict is the
prior's own (`VerdictSettings.from_config` without the `rl` section): the reward's checks judge a
candidate inside a container of a scene, and are off for an object judged alone.
"""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import torch
from omegaconf import OmegaConf
from tqdm import tqdm

from priors.non_objects import NON_OBJECT_KINDS, non_object
from priors.objectness import ObjectnessJudge
from src.geometry.chamfer import chamfer_distance
from src.geometry.mesh_extraction import surface_of_volume
from priors.rotation import random_angles, rotate, wrap_angle
from priors.symmetry import symmetric_yaw_error, yaw_matrix, yaw_symmetries
from priors.training_data import PriorBatchSampler
from priors.verdict_settings import VerdictSettings
from src.core.atomic import write_json, write_text
from src.data.object_store import ObjectKey
from src.data.render import render_gallery
from src.core.device import CPU, module_device
from src.core.seeding import derive_seed


def without_cut(data_cfg):
    """`data_cfg` with the cut augmentation off: a cut object is the "half object" non-object of the
    evaluation sets, so test and validation objects are always whole."""
    return OmegaConf.merge(data_cfg, {"objects": {"clutter": {"p_cut": 0.0}}})


def verdict_auc(object_chamfers, non_object_chamfers) -> float:
    """Threshold-free quality of the verdict: the probability that a single object's reconstruction
    Chamfer is below a non-object's (ROC AUC; 0.5 = no better than chance, 1 = separable at some δ_c).
    No reconstruction (inf) or no value (nan) ranks last."""
    from sklearn.metrics import roc_auc_score

    if not object_chamfers or not non_object_chamfers:
        return float("nan")
    scores = -np.nan_to_num(np.array([*object_chamfers, *non_object_chamfers], dtype=float), nan=1e9, posinf=1e9)
    labels = np.r_[np.ones(len(object_chamfers)), np.zeros(len(non_object_chamfers))]
    return float(roc_auc_score(labels, scores))


SWEEP_THRESHOLDS = (0.03, 0.04, 0.05, 0.06, 0.07, 0.08, 0.10, 0.12)


def threshold_sweep(per_class: dict, non_objects: dict, thresholds=SWEEP_THRESHOLDS) -> list[dict]:
    """The paper's Chamfer test at other δ_c, from the verdict Chamfers already measured: per
    threshold, objects accepted (mean over classes), non-objects accepted (mean over kinds) and the
    worst kind. For choosing δ_c on the validation split (`--split val`), never on test."""
    def rate(values, t):
        return float(np.mean(np.asarray(values, float) < t))

    rows = []
    for t in thresholds:
        kinds = {k: rate(v["verdict_chamfers"], t) for k, v in non_objects.items()}
        rows.append({"chamfer_threshold": float(t),
                     "objects_accept_rate": float(np.mean([rate(v["verdict_chamfers"], t) for v in per_class.values()])),
                     "non_objects_accept_rate": float(np.mean(list(kinds.values()))),
                     "worst_kind": max(kinds, key=kinds.get), "worst_kind_accept_rate": max(kinds.values())})
    return rows


def _percentile(values, q):
    """Percentile of the finite values (a reconstruction with no zero crossing counts as inf)."""
    finite = [v for v in values if np.isfinite(v)]
    return float(np.percentile(finite, q)) if finite else float("nan")


def _accept_rates(positives: list, typicalities: list, reference) -> dict:
    """Acceptance of the configured verdict ("accept_rate": Chamfer test and, with a latent reference,
    a typical latent) and of the paper's Chamfer test alone ("accept_rate_chamfer_only")."""
    chamfer_only = np.asarray(positives, dtype=bool)
    accepted = chamfer_only
    if reference is not None:
        accepted = chamfer_only & (np.nan_to_num(np.asarray(typicalities, float), nan=np.inf) <= reference.threshold)
    return {"accept_rate": float(np.mean(accepted)), "accept_rate_chamfer_only": float(np.mean(chamfer_only))}


@torch.no_grad()
def evaluate_prior(bundle: dict, out_dir: Path, objects_per_class: int | None = None, non_objects_per_kind: int | None = None,
                   cache_dir: str | None = None, progress: bool = True, split: str = "test") -> dict:
    prior_cfg, data_cfg, seed = bundle["prior_cfg"], bundle["data_cfg"], bundle["seed"]
    n_obj = int(objects_per_class or prior_cfg.evaluation.objects_per_class)
    n_non = int(non_objects_per_kind or prior_cfg.evaluation.non_objects_per_kind)
    data_cfg = without_cut(data_cfg)
    sampler = PriorBatchSampler(data_cfg, prior_cfg, seed, split, cache_dir or data_cfg.cache_dir, n_objects_per_class=n_obj)
    reference = bundle.get("latent_reference")
    # the prior's own verdict on single objects: the reward's checks (container, floor, superpoints) are off
    judge = ObjectnessJudge(bundle["orientation"], bundle["shape_prior"], VerdictSettings.from_config(prior_cfg, data_cfg),
                            bundle["diffusion"], reference, latent_gate=False)
    rng = np.random.default_rng(derive_seed(seed, "prior-eval"))
    gen = torch.Generator().manual_seed(derive_seed(seed, "prior-eval-torch"))
    n_points, mesh = int(prior_cfg.encoder.n_points), prior_cfg.mesh
    per_class: dict = {}
    gallery, titles = [], []

    def recon_cd(cloud: np.ndarray, truth: np.ndarray) -> float:
        centre = cloud.mean(axis=0)
        z = judge.latent(torch.from_numpy(cloud - centre).float()[None], 0)
        # the verdict's own volume (coarse to fine where configured: the same mesh as the dense grid)
        surface = surface_of_volume(judge.service.volumes(z)[0], float(mesh.grid_extent), int(mesh.n_surface_samples))
        return (float("inf"), None) if surface is None else (chamfer_distance(surface + centre, truth), surface + centre)

    bar = tqdm(total=len(sampler.keys), desc="prior/eval objects", disable=not progress)
    for category in data_cfg.categories:
        yaw, yaw_sym, cd_full, cd_clutter, accepted, verdict_cd, typ = [], [], [], [], [], [], []
        for i in range(n_obj):
            key = ObjectKey(str(category), split, i)
            truth = sampler.samples(key).surface
            truth = truth[rng.choice(len(truth), min(len(truth), 5000), replace=False)]
            cloud, _ = sampler.input_cloud(key, rng)
            angles = random_angles(1, gen, float(prior_cfg.orientation.max_tilt_deg))
            observed = rotate(torch.from_numpy(cloud - cloud.mean(0)).float()[None], angles)
            pred = bundle["orientation"](observed.to(module_device(bundle["orientation"]))).to(CPU)
            error = float(wrap_angle(pred[0, 0] - angles[0, 0]))
            yaw.append(math.degrees(abs(error)))
            yaw_sym.append(math.degrees(symmetric_yaw_error(error, yaw_symmetries(truth))))
            full = truth[rng.choice(len(truth), n_points, replace=False)]
            cd_full.append(recon_cd(full, truth)[0])
            cd, surface = recon_cd(cloud, truth)
            cd_clutter.append(cd)
            verdict = judge(observed[0].numpy(), seed=i)
            accepted.append(verdict.positive)
            verdict_cd.append(float(verdict.chamfer))
            typ.append(float(verdict.typicality))
            if i == 0 and surface is not None:
                gallery += [cloud, surface]
                titles += [f"{category}: cluttered input", f"{category}: reconstruction (CD {cd:.3f})"]
            bar.update()
        per_class[str(category)] = {"median_yaw_error_deg": _percentile(yaw, 50), "p90_yaw_error_deg": _percentile(yaw, 90),
                                    "median_yaw_error_symmetric_deg": _percentile(yaw_sym, 50),
                                    "symmetric_objects": float(np.mean([e < y - 1e-6 for e, y in zip(yaw_sym, yaw)])),
                                    "chamfer_full": _percentile(cd_full, 50), "chamfer_cluttered": _percentile(cd_clutter, 50),
                                    "reconstruction_failed": float(np.mean([not np.isfinite(v) for v in cd_full + cd_clutter])),
                                    **_accept_rates(accepted, typ, reference), "n": n_obj,
                                    "verdict_chamfers": verdict_cd, "typicalities": typ}
    bar.close()
    non: dict = {}
    keys = sampler.keys
    for kind in tqdm(NON_OBJECT_KINDS, desc="prior/eval non-objects", disable=not progress):
        verdicts, verdict_cd, typ = [], [], []
        for i in range(n_non):
            pts = non_object(kind, sampler.store, data_cfg, keys, rng, n_points, i, split)
            verdict = judge(pts @ yaw_matrix(rng.uniform(-math.pi, math.pi)).T, seed=i)
            verdicts.append(verdict.positive)
            verdict_cd.append(float(verdict.chamfer))
            typ.append(float(verdict.typicality))
        non[kind] = {**_accept_rates(verdicts, typ, reference), "n": n_non, "verdict_chamfers": verdict_cd,
                     "typicalities": typ}
    all_yaw = [v["median_yaw_error_deg"] for v in per_class.values()]
    object_cds = [c for v in per_class.values() for c in v["verdict_chamfers"]]
    non_cds = [c for v in non.values() for c in v["verdict_chamfers"]]
    summary = {"checkpoint": str(bundle["path"]), "kind": bundle["kind"], "split": split, "per_class": per_class, "non_objects": non,
               "objects_accept_rate": float(np.mean([v["accept_rate"] for v in per_class.values()])),
               "non_objects_accept_rate": float(np.mean([v["accept_rate"] for v in non.values()])),
               "objects_accept_rate_chamfer_only": float(np.mean([v["accept_rate_chamfer_only"] for v in per_class.values()])),
               "non_objects_accept_rate_chamfer_only": float(np.mean([v["accept_rate_chamfer_only"] for v in non.values()])),
               "latent_threshold": None if reference is None else reference.threshold,
               "verdict_auc": verdict_auc(object_cds, non_cds),
               "latent_check": reference is not None,
               # with the latent check: objects vs non-objects ranked by the candidate latent's k-NN
               # distance (no candidate ranks last), the same AUC as for the Chamfer
               "typicality_auc": (verdict_auc([t for v in per_class.values() for t in v["typicalities"]],
                                              [t for v in non.values() for t in v["typicalities"]])
                                  if reference is not None else float("nan")),
               "median_of_class_median_yaw_deg": float(np.median(all_yaw)),
               "median_of_class_median_yaw_symmetric_deg": float(np.median(
                   [v["median_yaw_error_symmetric_deg"] for v in per_class.values()])),
               "chamfer_threshold": float(data_cfg.chamfer_threshold),
               "threshold_sweep": threshold_sweep(per_class, non)}
    out_dir = Path(out_dir)
    write_json(out_dir / "prior_eval.json", summary)
    write_text(out_dir / "prior_eval.md", format_prior_table(summary) + "\n")
    if gallery:
        render_gallery(gallery, titles, out_dir / "prior_eval.png", columns=4)
    return summary


def _median_cd(entry: dict) -> str:
    """Median Chamfer of the verdict's reconstruction ('inf' when most had no surface)."""
    values = entry.get("verdict_chamfers")
    return "–" if not values else f"{float(np.median(values)):.3f}"


def format_prior_table(summary: dict) -> str:
    lines = [f"Prior `{summary['kind']}` ({summary['checkpoint']}), δ_c = {summary['chamfer_threshold']}, "
             f"{summary.get('split', 'test')} split", "",
             "| class | median yaw err (°) | p90 yaw err (°) | median, up to symmetry (°) | CD full | CD cluttered "
             "| no surface | verdict CD | accepted |",
             "|---|---|---|---|---|---|---|---|---|"]
    for c, v in summary["per_class"].items():
        sym = v.get("median_yaw_error_symmetric_deg", float("nan"))
        lines.append(f"| {c} | {v['median_yaw_error_deg']:.1f} | {v['p90_yaw_error_deg']:.1f} | {sym:.1f} | {v['chamfer_full']:.3f} | "
                     f"{v['chamfer_cluttered']:.3f} | {100 * v['reconstruction_failed']:.0f}% | "
                     f"{_median_cd(v)} | {100 * v['accept_rate']:.0f}% |")
    lines += ["", "| non-object | verdict CD | accepted |", "|---|---|---|"]
    for k, v in summary["non_objects"].items():
        lines.append(f"| {k} | {_median_cd(v)} | {100 * v['accept_rate']:.0f}% |")
    lines.append(f"\nMedian over classes of the median yaw error: {summary['median_of_class_median_yaw_deg']:.1f}°, "
                 f"{summary.get('median_of_class_median_yaw_symmetric_deg', float('nan')):.1f}° up to each object's own "
                 "symmetric turns (multiples of 90° that map its surface onto itself within 0.01 Chamfer).")
    lines.append("\nverdict CD: median Chamfer of the reward test's reconstruction (docs/design.md §2, step 4), positive below δ_c.")
    lines.append(f"\nverdict AUC (objects vs non-objects by verdict CD, 0.5 = chance): {summary.get('verdict_auc', float('nan')):.3f}")
    if summary.get("latent_check"):
        lines.append(f"\nLatent check on (`accepted`: Chamfer test and a typical latent, k-NN distance <= "
                     f"{summary['latent_threshold']:.2f}): typicality AUC {summary['typicality_auc']:.3f}; "
                     f"the Chamfer test alone (the paper's) accepts {100 * summary['objects_accept_rate_chamfer_only']:.0f}% "
                     f"of objects and {100 * summary['non_objects_accept_rate_chamfer_only']:.0f}% of non-objects")
    lines.append(f"\nObjects accepted: {100 * summary['objects_accept_rate']:.0f}%; non-objects accepted: "
                 f"{100 * summary['non_objects_accept_rate']:.0f}%")
    if summary.get("threshold_sweep"):
        lines += ["", "The Chamfer test at other δ_c (`data.chamfer_threshold`; choose it on `--split val`):", "",
                  "| δ_c | objects accepted | non-objects accepted | worst non-object kind |", "|---|---|---|---|"]
        lines += [f"| {r['chamfer_threshold']:.2f} | {100 * r['objects_accept_rate']:.0f}% | "
                  f"{100 * r['non_objects_accept_rate']:.0f}% | {r['worst_kind']} {100 * r['worst_kind_accept_rate']:.0f}% |"
                  for r in summary["threshold_sweep"]]
    return "\n".join(lines)
