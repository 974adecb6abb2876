"""`python -m src.train pipeline experiment=quick`: stage 1 -> stage 2 -> segmentation -> the table.

Runs, in one run directory (`runs/pipeline-<experiment>` unless `run.name=`), each stage in its
own sub-folder, skipping every stage that has already finished (`<stage>/stage.json`), so a
stopped pipeline resumes where it stopped:

    data       objects and rooms (cached)                 prior    f_R, f_G (+ diffusion)
    rl         container agents, pseudo-mask buffer       seg      segmentation branch on the pseudo masks
    random     ablation (3): random cylinders -> masks    seg_random  segmentation branch on those
    seg_gt     supervised upper bound (GT masks)          eval     every row on the test split
    rl_paper, seg_paper   the agent and its segmentation branch with none of our reward options
                          (each of `OUR_AGENT_OPTIONS` at the paper's value), run only when the
                          experiment turns one on and `baselines.paper_reward` is true
    seg_s1, seg_random_s1, ...   with `seg.network_seeds` > 1: each segmentation row's further
                          networks (seed + 1, ...) on the same targets; the row is their mean

The table (`results/<experiment>/table.{md,csv,json}`) has, in the paper's column order: GrabS
(ours: segmentation branch on the agent's masks), GrabS with the paper's reward only (when it
differs), the EFEM-style search, HDBSCAN, random
containers (3), discovery branch only (4), and the supervised upper bound, with the paper's
synthetic-room numbers beside ours where the paper has them, and the verdict budgets of the agent
and the random containers. Pictures of the first test rooms
(input | ground truth | prediction) and the wall time of each stage go beside it.
"""
from __future__ import annotations

import csv
import io
import json
import shutil
import threading
import time
from pathlib import Path

import numpy as np
import torch
from omegaconf import DictConfig, OmegaConf

from priors.verdict_settings import OUR_REWARD_CHECKS
from src.core.atomic import write_json, write_text
from src.core.config import config_to_yaml, repo_path
from src.baselines.random_containers import verdict_budget
from src.core.device import resolve_device
from src.core.errors import GrabsError
from src.evaluation.metrics import METRIC_COLUMNS, format_table
from src.stages.seg import network_seed

PAPER_SYNTHETIC = {   # paper, synthetic rooms, class-agnostic (AP, AP50, AP25); docs/design.md §4
    "GrabS (ours)": (58.7, 85.0, 90.6), "EFEM-style search": (20.7, 34.1, 46.6),
    "HDBSCAN": (7.6, 12.5, 23.4), "Supervised upper bound (GT masks)": (84.1, 96.0, 96.7)}

# Our options of the agent's containers, reward (the verdict's checks: priors/verdict_settings.py) and
# pseudo masks (configs/rl/ppo.yaml), each with the paper's value.
OUR_AGENT_OPTIONS = {"rl.container.floor_margin": None, "rl.container.structure.distance": None,
                     **OUR_REWARD_CHECKS, "rl.masks.min_hits": 1}


def paper_agent_overrides(cfg: DictConfig) -> dict:
    """{key: the paper's value} for each of `OUR_AGENT_OPTIONS` that `cfg` turns on (empty: cfg is the paper's agent)."""
    return {k: paper for k, paper in OUR_AGENT_OPTIONS.items() if OmegaConf.select(cfg, k) != paper}


def paper_reward_row(cfg: DictConfig) -> dict:
    """The overrides of the paper-reward row (stages rl_paper, seg_paper); empty, so no such row, when
    cfg is the paper's agent or `baselines.paper_reward` is false."""
    return paper_agent_overrides(cfg) if bool(cfg.baselines.paper_reward) else {}


def _with(cfg: DictConfig, **dotted) -> DictConfig:
    """A copy of cfg with dotted keys replaced."""
    out = OmegaConf.create(OmegaConf.to_container(cfg, resolve=False))
    for key, value in dotted.items():
        OmegaConf.update(out, key, value, merge=False)
    return out


def seed_stage(name: str, k: int) -> str:
    """The stage of a segmentation row's k-th network seed: `name`, then `name_s1`, `name_s2`, ..."""
    return name if k == 0 else f"{name}_s{k}"


def mean_over_seeds(results: list[dict], first_seed: int) -> dict:
    """One row from the evaluations of its networks (seeds first_seed, first_seed + 1, ...): each metric
    the mean, `per_network_seed` {seed: {AP, AP50, AP25}} when there are several; else the one result."""
    if len(results) == 1:
        return results[0]
    out = {m: float(np.mean([r[m] for r in results])) for m in METRIC_COLUMNS}
    out |= {k: results[0][k] for k in ("seconds_per_scene_median", "scenes") if k in results[0]}
    out["per_network_seed"] = {str(first_seed + k): {m: r[m] for m in ("AP", "AP50", "AP25")}
                               for k, r in enumerate(results)}
    return out


def _jsonable(x):
    """Summaries as JSON: numbers, strings, lists and dicts kept, anything else as its str()."""
    if isinstance(x, dict):
        return {str(k): _jsonable(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_jsonable(v) for v in x]
    return x if isinstance(x, (int, float, str, bool)) or x is None else str(x)


class StageClock:
    """Wall time of one stage across interruptions: `path` holds the seconds of earlier runs of the
    stage, rewritten every `every` seconds while it runs, so a killed and resumed stage reports its
    whole time (up to one interval lost per kill)."""

    def __init__(self, path: Path, every: float = 10.0, clock=time.time):
        self.path, self.every, self.clock = Path(path), float(every), clock
        self.before = float(json.loads(self.path.read_text())["seconds"]) if self.path.exists() else 0.0
        self._stop = threading.Event()

    def seconds(self) -> float:
        return self.before + self.clock() - self._t0

    def write(self) -> None:
        """Record the stage's seconds so far (the heartbeat; what a kill leaves on disk)."""
        write_json(self.path, {"seconds": self.seconds()})

    def _beat(self) -> None:
        while not self._stop.wait(self.every):
            self.write()

    def __enter__(self) -> "StageClock":
        self._t0 = self.clock()
        self._thread = threading.Thread(target=self._beat, daemon=True)
        self._thread.start()
        return self

    def __exit__(self, *exc) -> None:
        self._stop.set()
        self._thread.join()
        self.write()


class Pipeline:
    def __init__(self, cfg: DictConfig, run_dir: Path):
        self.cfg, self.root = cfg, Path(run_dir)
        self.results_dir = Path(cfg.run.results) / str(cfg.choices.experiment)
        self.timings: dict[str, float] = {}
        n = cfg.seg.network_seeds
        if not isinstance(n, int) or isinstance(n, bool) or n < 1:
            raise GrabsError(f"seg.network_seeds must be an integer >= 1, got {n!r}")

    def stage(self, name: str, fn) -> dict:
        """Run `fn(run_dir)` unless `<root>/<name>/stage.json` says it finished; returns its summary."""
        marker = self.root / name / "stage.json"
        if marker.exists():
            done = json.loads(marker.read_text())
            self.timings[name] = float(done["seconds"])
            print(f"[pipeline] {name}: already done ({done['seconds']:.0f} s)")
            return done["summary"]
        (self.root / name / "checkpoints").mkdir(parents=True, exist_ok=True)
        clock = StageClock(self.root / name / "elapsed.json")
        print(f"[pipeline] {name} ..." + (f" (resumed after {clock.before:.0f} s)" if clock.before else ""))
        with clock:
            summary = fn(self.root / name) or {}
        seconds = clock.seconds()
        self.timings[name] = seconds
        write_json(marker, {"seconds": seconds, "summary": _jsonable(summary)})
        print(f"[pipeline] {name}: {seconds:.0f} s")
        return summary

    # --- the stages -----------------------------------------------------------------------------
    def run(self) -> dict:
        from src.stages.data import run_data_stage
        from src.stages.prior import train_prior

        cfg = self.cfg
        self.stage("data", lambda d: run_data_stage(cfg, d))
        self.oracle = cfg.prior.kind == "oracle"          # diagnostics only: ground-truth verdicts
        pretrained = None if self.oracle or not cfg.prior.pretrained else repo_path(str(cfg.prior.pretrained))
        if pretrained is not None:
            self.stage("prior", lambda d: self._evaluate_pretrained(pretrained, d))
        elif not self.oracle:
            self.stage("prior", lambda d: train_prior(cfg, d))
        prior_ckpt = None if self.oracle else str(pretrained or self.root / "prior" / "checkpoints" / "prior.pt")
        self.rl_cfg = _with(cfg, **{"rl.prior_checkpoint": prior_ckpt})
        self.stage("rl", self._rl)
        self.seg_stages("seg", "pseudo", self.root / "rl" / "pseudo_masks")
        self.stage("random", self._random_containers)
        self.seg_stages("seg_random", "pseudo", self.root / "random" / "pseudo_masks")
        self.seg_stages("seg_gt", "gt", None)
        self.paper_reward = paper_reward_row(cfg)
        if self.paper_reward:
            print(f"[pipeline] the paper-reward row turns off: {', '.join(self.paper_reward)}")
            self.paper_cfg = _with(self.rl_cfg, **self.paper_reward)
            self.stage("rl_paper", lambda d: self._rl(d, self.paper_cfg))
            self.seg_stages("seg_paper", "pseudo", self.root / "rl_paper" / "pseudo_masks", self.paper_cfg)
        self.segmentation_stages = sorted(k for k in self.timings if k.startswith("seg"))
        marker = self.root / "eval" / "stage.json"
        if marker.exists() and json.loads(marker.read_text())["summary"].get("segmentation_stages") != self.segmentation_stages:
            print("[pipeline] eval: the segmentation stages differ from those it evaluated; evaluating again")
            marker.unlink()
        rows = self.stage("eval", self._evaluate_rows)
        return self.write_table(rows)

    def _evaluate_pretrained(self, path: Path, run_dir: Path) -> dict:
        """`prior.pretrained`: the prior stage only evaluates that bundle (`src.evaluate prior`'s table
        in `<run>/prior/eval/`); stage 2 then uses it."""
        from priors.bundle import load_prior_bundle
        from priors.evaluation import evaluate_prior

        if not path.exists():
            raise GrabsError(f"prior.pretrained: {path} does not exist (set prior.pretrained=null to train a prior)")
        bundle = load_prior_bundle(path, resolve_device(self.cfg.device))
        kinds = (str(bundle["kind"]), str(self.cfg.prior.kind))
        if kinds[0] != kinds[1] and "diffusion" in kinds:     # a diffusion prior's verdict samples its latent
            raise GrabsError(f"prior.pretrained: {path} is a prior of kind {kinds[0]} but prior={kinds[1]}; "
                             "choose the matching prior or set prior.pretrained=null to train one")
        if kinds[0] != kinds[1]:     # VAE and AE verdicts are one procedure: the encoder's mean latent
            print(f"[pipeline] prior.pretrained: {path} is a prior of kind {kinds[0]} and is used as it is "
                  f"(prior={kinds[1]} applies to a prior trained with prior.pretrained=null)")
        e = self.cfg.prior.evaluation
        s = evaluate_prior(bundle, run_dir / "eval", int(e.objects_per_class), int(e.non_objects_per_kind),
                           str(self.cfg.data.cache_dir), progress=bool(self.cfg.run.progress))
        return {"pretrained": str(path), **{k: s[k] for k in ("verdict_auc", "objects_accept_rate", "non_objects_accept_rate",
                                                               "median_of_class_median_yaw_symmetric_deg")}}

    def _rl(self, run_dir: Path, cfg: DictConfig | None = None) -> dict:
        from src.rl.trainer import RLTrainer

        return RLTrainer(self.rl_cfg if cfg is None else cfg, run_dir).train()

    def seg_stages(self, name: str, targets: str, store: Path | None, cfg: DictConfig | None = None) -> None:
        """One segmentation row: `seg.network_seeds` stages `name`, `name_s1`, ..., the k-th trained with
        network seed `seg.seed` (or the run's) + k on the same targets."""
        cfg = self.cfg if cfg is None else cfg
        for k in range(int(cfg.seg.network_seeds)):
            seeded = cfg if k == 0 else _with(cfg, **{"seg.seed": network_seed(cfg) + k})
            self.stage(seed_stage(name, k), lambda d, c=seeded: self._seg(d, targets, store, c))

    def _seg(self, run_dir: Path, targets: str, store: Path | None, cfg: DictConfig | None = None) -> dict:
        """The segmentation branch on `store`'s masks (read as `cfg`, default the run's, says) or on GT."""
        from src.masks.store import PseudoMaskStore
        from src.stages.seg import train_seg

        cfg = self.cfg if cfg is None else cfg
        over = {"seg.targets": targets}
        if store is not None:
            if not PseudoMaskStore(store, int(cfg.rl.masks.min_hits)).scene_ids():
                print(f"[pipeline] {store} holds no pseudo mask: nothing to train on; the row predicts nothing")
                return {"skipped": "no pseudo masks"}
            over["seg.pseudo_masks"] = str(store)
        return train_seg(_with(cfg, **over), run_dir)

    def _service(self):
        from src.rl.reward import build_reward_service

        return build_reward_service(self.rl_cfg, self.rl_cfg.rl.prior_checkpoint)

    def _random_containers(self, run_dir: Path) -> dict:
        from src.baselines.random_containers import run_random_containers

        return run_random_containers(self.rl_cfg, run_dir, self._service())

    def _evaluate_rows(self, run_dir: Path) -> dict:
        """Every row on the test split, by the same evaluator; returns {row: metrics}."""
        from src.baselines.build import build_baseline
        from segmentation.bundle import load_seg_bundle
        from src.evaluation.seg import evaluate_model, evaluate_predictor

        cfg, seed = self.rl_cfg, int(self.cfg.seed)
        min_points, progress = int(cfg.seg.evaluation.min_points), bool(cfg.run.progress)
        pictures = run_dir / "pictures"

        def predictor_row(name: str, predict) -> dict:
            torch.manual_seed(seed)
            return evaluate_predictor(predict, cfg.data, "test", seed, min_points, progress=progress,
                                      pictures=pictures / name, desc=name)

        def seg_model_row(stage: str, pics: bool) -> dict:
            if not (self.root / stage / "checkpoints" / "seg.pt").exists():      # no pseudo masks: no model
                return predictor_row(stage, lambda scene: (np.zeros((0, scene.num_points), bool), np.zeros(0)))
            # every row is post-processed as this run's config says (`seg.inference`)
            model, _ = load_seg_bundle(self.root / stage, resolve_device(cfg.device),
                                       OmegaConf.to_container(cfg.seg.inference))
            return evaluate_model(model, cfg.data, "test", seed, min_points, progress=progress,
                                  pictures=pictures / stage if pics else None)

        def seg_row(stage: str, pics: bool = False) -> dict:
            """The row's metrics averaged over its network seeds (pictures from the first)."""
            return mean_over_seeds([seg_model_row(seed_stage(stage, k), pics and k == 0)
                                    for k in range(int(cfg.seg.network_seeds))], network_seed(cfg))

        service = self._service()
        rows = {"GrabS (ours)": seg_row("seg", pics=True)}
        if self.paper_reward:
            rows["GrabS, paper reward only"] = seg_row("seg_paper")
        rows |= {"EFEM-style search": predictor_row("efem", build_baseline("efem", cfg, service)),
                "HDBSCAN": predictor_row("hdbscan", build_baseline("hdbscan", cfg)),
                "Random containers (ablation 3)": seg_row("seg_random"),
                "Discovery branch only (ablation 4)": predictor_row(
                    "discovery", build_baseline("discovery", cfg, service, self.root / "rl")),
                "Supervised upper bound (GT masks)": seg_row("seg_gt", pics=True)}
        keep = [*METRIC_COLUMNS, "seconds_per_scene_median", "scenes", "per_network_seed"]
        return {"rows": {k: {m: v[m] for m in keep if m in v} for k, v in rows.items()},
                "segmentation_stages": self.segmentation_stages}

    # --- the table ------------------------------------------------------------------------------
    def write_buffer_analysis(self, out: Path) -> None:
        """`<results>/buffers.{md,json,png}`: what the agents' and the random containers' buffers hold
        against the training rooms' ground truth (a diagnostic: `src/evaluation/buffer_analysis.py`)."""
        from src.evaluation.buffer_analysis import analyse_buffer, buffer_instances, write_buffer_analysis

        stores = {"agent": "rl", "agent, paper reward": "rl_paper", "random containers": "random"}
        roots = {k: self.root / v / "pseudo_masks" for k, v in stores.items()
                 if (self.root / v / "pseudo_masks" / "buffer.json").exists()}
        if not roots:
            return
        instances = buffer_instances(self.cfg.data, int(self.cfg.seed), list(roots.values()))
        paper_hits = OUR_AGENT_OPTIONS["rl.masks.min_hits"]
        results = {k: analyse_buffer(r, instances, min_hits=paper_hits if k == "agent, paper reward"
                                     else int(self.cfg.rl.masks.min_hits)) for k, r in roots.items()}
        write_buffer_analysis(results, out / "buffers", "Pseudo-mask buffers of the training rooms, against ground "
                                                        "truth (a diagnostic, never used to train)")

    def budget_line(self) -> str:
        """The verdicts the agent and the random containers had, as the table states them."""
        b = verdict_budget(self.cfg)

        def say(x):
            return f"{x['verdicts_per_room']} verdicts in each of {x['rooms']} training rooms ({x['verdicts_per_room'] * x['rooms']})"

        mode = self.cfg.baselines.random_containers.mode
        return (f"Verdict budgets: the agent (GrabS rows) {say(b['agent'])}; random containers "
                f"(`baselines.random_containers.mode={mode}`) {say(b['random_containers'])}.")

    def write_table(self, evaluated: dict) -> dict:
        rows = evaluated["rows"]
        out = self.results_dir
        out.mkdir(parents=True, exist_ok=True)
        title = f"# {self.cfg.data.name}, test split (`experiment={self.cfg.choices.experiment}`)"
        if self.cfg.prior.kind == "oracle":
            title += " — ORACLE PRIOR (ground-truth verdicts): a diagnostic, not the method's result"
        lines = [title, "",
                 format_table(rows), "", "Paper (synthetic rooms, AP / AP50 / AP25):", "",
                 "| Method | AP | AP50 | AP25 |", "|---|---|---|---|"]
        lines += [f"| {k} | {a} | {b} | {c} |" for k, (a, b, c) in PAPER_SYNTHETIC.items()]
        lines += ["", self.budget_line()]
        seeded = {k: r["per_network_seed"] for k, r in rows.items() if len(r.get("per_network_seed", {})) > 1}
        if seeded:
            lines += ["", f"Segmentation rows: the mean over {int(self.cfg.seg.network_seeds)} network seeds "
                          "(`seg.network_seeds`) on the same targets; AP50 per seed: " + "; ".join(
                              f"{k} " + ", ".join(f"{100 * m['AP50']:.1f}" for m in v.values()) for k, v in seeded.items())]
        lines += ["", "Wall time per stage (s): " + ", ".join(f"{k} {v:.0f}" for k, v in self.timings.items()),
                  f"total {sum(self.timings.values()):.0f} s"]
        write_text(out / "table.md", "\n".join(lines) + "\n")
        buf = io.StringIO()
        w = csv.writer(buf)
        w.writerow(["method", *METRIC_COLUMNS])
        for k, r in rows.items():
            w.writerow([k, *[r.get(m) for m in METRIC_COLUMNS]])
        write_text(out / "table.csv", buf.getvalue())
        write_json(out / "table.json", {"rows": rows, "paper": PAPER_SYNTHETIC, "timings_seconds": self.timings,
                                        "verdict_budget": verdict_budget(self.cfg)})
        write_text(out / "config.yaml", config_to_yaml(self.cfg))
        self.write_buffer_analysis(out)
        pics = self.root / "eval" / "pictures"
        if pics.exists():
            shutil.copytree(pics, out / "pictures", dirs_exist_ok=True)
        print("\n".join(lines))
        return {"table": str(out / "table.md"), **{f"seconds_{k}": v for k, v in self.timings.items()}}


def run_pipeline(cfg: DictConfig, run_dir: Path) -> dict:
    return Pipeline(cfg, run_dir).run()
