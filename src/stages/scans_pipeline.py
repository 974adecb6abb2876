"""`python -m src.train pipeline experiment=scans data.root=MY_SCANS`: GrabS on a folder of your own scans.

Stages, in one run directory, each skipped once finished (as `src/stages/pipeline.py`):

    prior      where the scans carry labels: the prior's verdict on crops of them (evaluation only)
    rl         container agents on the scans (points and colours only), pseudo-mask buffer
    seg        the segmentation branch on those pseudo masks (`seg.network_seeds` networks)
    random     ablation (3): random actions with the agent's checks and verdicts -> masks
    seg_random the segmentation branch on those
    eval       every scan segmented by the GrabS model (`<run>/eval/segmented/`: masks, coloured .ply,
               pictures, the ScanNet export), and, where labels exist, the table: GrabS, random
               containers and the shipped synthetic model (`baselines.synthetic_model`), class agnostic
               over `data.segmentation.eval_class_ids` and on chairs (`data.segmentation.chair_class_id`)

The table goes to `<run.results>/<experiment>/table.{md,csv,json}` with the paper's ScanNet numbers beside.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np
import torch
from omegaconf import DictConfig, OmegaConf

from src.core.atomic import write_json, write_text
from src.core.config import config_to_yaml, repo_path
from src.core.device import resolve_device, to_numpy
from src.core.errors import GrabsError
from src.evaluation.metrics import METRIC_COLUMNS, InstanceEvaluator, format_table
from src.evaluation.label_ids import AGNOSTIC_LABEL_ID
from src.stages.pipeline import Pipeline, _with, mean_over_seeds, seed_stage
from src.stages.seg import network_seed

# published label-free numbers on ScanNet (AP, AP50, AP25; None: not given); docs/real_scans.md
PAPER_SCANNET = {"GrabS, chairs (paper, ScanNet val)": (46.7, 71.5, 82.9),
                 "GrabS, class agnostic (ScanNet val)": (None, 27.2, None),
                 "Part2Object, class agnostic (ScanNet val)": (None, 38.4, None),
                 "FoundObj, class agnostic, 2D features (ScanNet val)": (None, 46.2, None)}


class ScanEvaluation:
    """One method's class-agnostic and chair-mode evaluators over the labelled scans."""

    def __init__(self, data_cfg, min_points: int):
        seg = data_cfg.segmentation
        self.agnostic = InstanceEvaluator(class_ids=list(seg.eval_class_ids) if seg.eval_class_ids is not None else None,
                                          min_points=min_points, void_semantic_ids=(0,) if seg.eval_class_ids is None else ())
        chair = seg.get("chair_class_id")
        self.chair = None if chair is None else InstanceEvaluator(class_ids=[int(chair)], min_points=min_points)
        self.scenes = 0

    def add(self, scene, masks: np.ndarray, scores: np.ndarray) -> None:
        if not (scene.instance > 0).any():
            return
        self.scenes += 1
        for ev in (self.agnostic, self.chair):
            if ev is not None:
                ev.add(masks, scores, scene.instance, scene.semantic)

    def result(self) -> dict | None:
        if not self.scenes:
            return None
        out = {m: self.agnostic.compute()[m] for m in METRIC_COLUMNS} | {"scenes": self.scenes}
        if self.chair is not None:
            out["chair"] = {m: self.chair.compute()[m] for m in METRIC_COLUMNS}
        return out


class ScansPipeline(Pipeline):
    def run(self) -> dict:
        cfg = self.cfg
        if cfg.data.kind != "scans":
            raise GrabsError(f"the scans pipeline runs on data=scans, not data.kind={cfg.data.kind!r}")
        if not cfg.prior.pretrained:
            raise GrabsError("experiment=scans discovers with a pretrained prior: set prior.pretrained")
        prior = repo_path(str(cfg.prior.pretrained))
        if not prior.exists():
            raise GrabsError(f"prior.pretrained: {prior} does not exist")
        self.rl_cfg = _with(cfg, **{"rl.prior_checkpoint": str(prior)})
        self.stage("prior", lambda d: self._prior_on_crops(prior, d))
        self.stage("rl", self._rl)
        self.seg_stages("seg", "pseudo", self.root / "rl" / "pseudo_masks")
        self.stage("random", self._random_containers)
        self.seg_stages("seg_random", "pseudo", self.root / "random" / "pseudo_masks")
        self.segmentation_stages = sorted(k for k in self.timings if k.startswith("seg"))
        rows = self.stage("eval", self._evaluate_rows)
        return self.write_table(rows)

    def _prior_on_crops(self, prior: Path, run_dir: Path) -> dict:
        from priors.bundle import load_prior_bundle
        from src.evaluation.prior_crops import evaluate_prior_on_scans

        e, obj = self.cfg.prior.evaluation, self.cfg.prior.objectness
        try:
            s = evaluate_prior_on_scans(load_prior_bundle(prior, resolve_device(self.cfg.device)), self.cfg.data.root,
                                        run_dir / "eval", int(e.non_objects_per_kind), scale=obj.input_scale,
                                        class_ids=list(self.cfg.data.segmentation.eval_class_ids),
                                        seed=int(self.cfg.seed), progress=bool(self.cfg.run.progress))
        except GrabsError as exc:          # unlabelled scans: there is nothing to judge the prior against
            print(f"[pipeline] prior on scan crops: skipped ({exc})")
            return {"skipped": str(exc)}
        return {k: s[k] for k in ("verdict_auc", "objects_accept_rate", "non_objects_accept_rate")}

    def _evaluate_rows(self, run_dir: Path) -> dict:
        """Every scan through each row's model; the GrabS model's outputs written per scan."""
        from src.data.datasets import iter_scenes
        from segmentation.bundle import load_seg_bundle
        from src.evaluation.prediction_outputs import write_outputs

        cfg, seed = self.cfg, int(self.cfg.seed)
        device, min_points = resolve_device(cfg.device), int(cfg.seg.evaluation.min_points)
        inference = OmegaConf.to_container(cfg.seg.inference)
        models: dict[str, list] = {}
        for row, stage in (("GrabS (ours)", "seg"), ("Random containers (ablation 3)", "seg_random")):
            stages = [self.root / seed_stage(stage, k) for k in range(int(cfg.seg.network_seeds))]
            models[row] = [load_seg_bundle(d, device, inference)[0] if (d / "checkpoints" / "seg.pt").exists() else None
                           for d in stages]
        synthetic = cfg.baselines.get("synthetic_model")
        if synthetic:   # the shipped model as it is: its own post-processing
            models["Shipped synthetic model (no training on these scans)"] = [load_seg_bundle(repo_path(str(synthetic)), device)[0]]
        evals = {row: [ScanEvaluation(cfg.data, min_points) for _ in nets] for row, nets in models.items()}
        out = run_dir / "segmented"
        out.mkdir(parents=True, exist_ok=True)
        for scene in iter_scenes(cfg.data, "test", seed):
            for row, nets in models.items():
                for k, net in enumerate(nets):
                    torch.manual_seed(seed)
                    if net is None:       # no pseudo masks, so no model: it predicts nothing
                        masks, scores = np.zeros((0, scene.num_points), bool), np.zeros(0)
                    else:
                        m, s = net.segment_scene(scene)
                        masks, scores = to_numpy(m), to_numpy(s)
                    evals[row][k].add(scene, masks, scores)
                    if row == "GrabS (ours)" and k == 0:
                        write_outputs(out, scene.scene_id, scene, masks, scores, AGNOSTIC_LABEL_ID, scannet=True)
        rows = {}
        for row, per_net in evals.items():
            results = [e.result() for e in per_net]
            if results[0] is not None:
                rows[row] = _with_chair(mean_over_seeds(results, network_seed(cfg)), results)
        return {"rows": rows, "segmented": str(out), "segmentation_stages": self.segmentation_stages}

    def write_table(self, evaluated: dict) -> dict:
        rows, out = evaluated["rows"], self.results_dir
        out.mkdir(parents=True, exist_ok=True)
        lines = [f"# {self.cfg.data.root} (`experiment={self.cfg.choices.experiment}`)", ""]
        if rows:
            ids = list(self.cfg.data.segmentation.eval_class_ids or [])
            lines += [f"Class agnostic over the classes {ids} (others void):", "", format_table(rows), ""]
            chairs = {k: v["chair"] for k, v in rows.items() if "chair" in v}
            if chairs:
                lines += [f"Chairs (semantic id {self.cfg.data.segmentation.chair_class_id}):", "", format_table(chairs), ""]
            lines += ["Published label-free numbers on ScanNet (AP / AP50 / AP25):", "",
                      "| Method | AP | AP50 | AP25 |", "|---|---|---|---|"]
            lines += [f"| {k} | " + " | ".join("" if x is None else str(x) for x in v) + " |" for k, v in PAPER_SCANNET.items()]
        else:
            lines += ["The scans carry no labels: no table; the segmented scans are in " + evaluated["segmented"]]
        lines += ["", self.budget_line(), "",
                  "Wall time per stage (s): " + ", ".join(f"{k} {v:.0f}" for k, v in self.timings.items()),
                  f"total {sum(self.timings.values()):.0f} s"]
        write_text(out / "table.md", "\n".join(lines) + "\n")
        write_text(out / "table.csv", "method," + ",".join(METRIC_COLUMNS) + ",chair_AP,chair_AP50,chair_AP25\n" + "".join(
            f"{k}," + ",".join(str(r.get(m)) for m in METRIC_COLUMNS) + ","
            + ",".join(str(r.get("chair", {}).get(m)) for m in ("AP", "AP50", "AP25")) + "\n" for k, r in rows.items()))
        write_json(out / "table.json", {"rows": rows, "paper_scannet": PAPER_SCANNET, "timings_seconds": self.timings,
                                        "segmented": evaluated["segmented"]})
        write_text(out / "config.yaml", config_to_yaml(self.cfg))
        print("\n".join(lines))
        return {"table": str(out / "table.md"), **{f"seconds_{k}": v for k, v in self.timings.items()}}


def _with_chair(row: dict, results: list[dict]) -> dict:
    """`mean_over_seeds` keeps the class-agnostic metrics; the chair ones are averaged the same way."""
    if "chair" in results[0]:
        row["chair"] = {m: float(np.mean([r["chair"][m] for r in results])) for m in METRIC_COLUMNS}
    return row


def run_scans_pipeline(cfg: DictConfig, run_dir: Path) -> dict:
    return ScansPipeline(cfg, run_dir).run()
