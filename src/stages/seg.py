"""`python -m src.train seg`: the segmentation branch trained on pseudo masks (or, labelled as the
supervised upper bound, on ground-truth instances with `seg.targets=gt`).

Pseudo masks come from the store `train rl` writes (src/masks/store.py); the store is re-read
before every epoch, so training picks up masks added while RL is still running. Scenes without
any mask are skipped. Checkpoints are written atomically every `seg.checkpoint_every` epochs
and a run started again with the same `run.name` resumes from the last one. The final bundle
is `checkpoints/seg.pt`; the test split is evaluated at the end (`seg_eval.{json,md}`).

Under `torchrun --nproc-per-node N` the global batch `seg.batch_size` is drawn and augmented as in
one process, each rank trains on its share of it and DistributedDataParallel averages the
gradients (src/core/distributed.py); only rank 0 writes logs, checkpoints and the evaluation.

The network trains on `device` (cpu | cuda | cuda:N) with the forward and loss under `amp`
(off | bf16 | fp16, CUDA only; fp16 with a loss scaler). Augmentation and subset draws stay on
CPU generators, so a seed draws the same scenes and points on every device.
"""
from __future__ import annotations

import math
import time
from pathlib import Path

import numpy as np
import torch
from omegaconf import DictConfig
from segmentation.build import build_criterion, build_model
from tqdm import tqdm

from segmentation.augment import augment_points
from segmentation.backbone import with_colour_inputs
from segmentation.bundle import SEG_FORMAT, read_seg_payload, write_seg_bundle
from src.core.checkpoint import load_weights
from src.core.config import repo_path
from src.core import distributed
from src.core.device import autocast, grad_scaler, precision, resolve_device, scaled_step, to_device
from src.data.datasets import iter_scenes
from src.data.scene import Scene
from src.core.errors import GrabsError
from src.masks.store import PseudoMaskStore
from src.core.run_dir import check_config, record_config
from src.core.run_logger import RunLogger
from src.core.train_state import resume_train_state, save_train_state
from src.core.seeding import derive_seed
from src.evaluation.seg import evaluate_model, method_label, write_seg_eval

# keys applied afresh when the bundle is written and evaluated: a resumed run may change them
SEG_FINAL = ("seg.inference.*", "seg.evaluation.*")


def gt_instance_masks(scene: Scene, class_ids=None) -> np.ndarray:
    """Ground-truth instances of a scene as masks (T, N) bool (instance > 0; only `class_ids` if given)."""
    ids = np.unique(scene.instance[scene.instance > 0])
    masks = scene.instance[None, :] == ids[:, None]
    if class_ids is not None and len(ids):
        # an instance's class is the majority semantic of its points
        major = np.array([np.bincount(scene.semantic[m]).argmax() for m in masks])
        masks = masks[np.isin(major, list(class_ids))]
    return masks


def pseudo_store_path(cfg: DictConfig) -> Path:
    if cfg.seg.pseudo_masks is None:
        raise GrabsError("seg.targets=pseudo needs seg.pseudo_masks=<the pseudo_masks folder of a `train rl` run> "
                         "(or seg.targets=gt for the supervised upper bound)")
    return Path(cfg.seg.pseudo_masks)


def network_seed(cfg: DictConfig) -> int:
    """`seg.seed`, or the run's `seed` when null: the network's initial weights and every epoch's draws
    (order, augmentation, attention subsets). The rooms always follow the run's seed, so one buffer
    can be trained on with several network seeds."""
    s = cfg.seg.get("seed")
    return int(cfg.seed if s is None else s)


def lr_factor(schedule: str, progress: float) -> float:
    """Multiplier of the base LR at `progress` in (0, 1], the fraction of training done after the
    step: constant, or onecycle (linear warm-up over the first 5%, then cosine to 0 at the end).
    Progress counts epochs and each epoch's own batches, so the schedule ends at 0 however many
    scenes have pseudo masks (a store re-read each epoch may cover only part of the rooms)."""
    if schedule == "constant":
        return 1.0
    if schedule == "onecycle":
        warm = 0.05
        if progress < warm:
            return progress / warm
        return 0.5 * (1.0 + math.cos(math.pi * min(1.0, (progress - warm) / (1.0 - warm))))
    raise GrabsError(f"unknown seg.schedule '{schedule}'; valid: constant, onecycle")


class SegTrainer:
    """Owns the model, the optimiser, the scenes and the targets of one run directory."""

    def __init__(self, cfg: DictConfig, run_dir: Path):
        self.cfg, self.run_dir = cfg, Path(run_dir)
        self.ckpt_dir = self.run_dir / "checkpoints"
        check_config(self.run_dir, cfg, SEG_FINAL)       # a resumed run keeps its config
        s = cfg.seg
        if s.targets not in ("pseudo", "gt"):
            raise GrabsError(f"seg.targets must be pseudo or gt, got {s.targets!r}")
        self.scenes = list(iter_scenes(cfg.data, "train", int(cfg.seed)))
        if not self.scenes:
            raise GrabsError("no training scenes")
        self.store = (PseudoMaskStore(pseudo_store_path(cfg), int(cfg.rl.masks.min_hits)) if s.targets == "pseudo"
                      else None)
        self.device, self.amp = resolve_device(cfg.device), precision(cfg.amp)
        self.ranks = distributed.current()
        torch.manual_seed(derive_seed(network_seed(cfg), "seg-init"))
        # built (and initialised) on the CPU, then moved: the same initial weights on every device
        self.model = to_device(build_model(s, cfg.data), self.device)
        if self.model.colour:
            uncoloured = [sc.scene_id for sc in self.scenes if sc.colors is None]
            if uncoloured:
                raise GrabsError(f"seg.backbone.colour needs coloured scenes, and {uncoloured[0]} has none "
                                 f"({len(uncoloured)} of {len(self.scenes)}; synthetic rooms: data.rooms.colours=per_class)")
        if s.get("init_from"):
            self._init_from(repo_path(str(s.init_from)))
        self.criterion = build_criterion(s.loss)
        self.optimiser = torch.optim.AdamW(self.model.parameters(), lr=float(s.lr), weight_decay=float(s.weight_decay))
        self.scaler = grad_scaler(self.device, self.amp)  # fp16 on CUDA only; a pass-through otherwise
        self.logger = RunLogger.for_run(self.run_dir, cfg) if self.ranks.is_main else None

    def targets(self) -> dict[str, np.ndarray]:
        """scene_id -> target masks (T, N) bool for every scene that has any (re-read each epoch)."""
        out = {}
        class_ids = self.cfg.data.segmentation.eval_class_ids
        if self.store is not None:
            self.store.refresh()                      # what RL flushed since the last epoch
        for scene in self.scenes:
            if self.store is None:
                masks = gt_instance_masks(scene, class_ids)
            else:
                masks, _ = self.store.load(scene.scene_id)
                if len(masks) and masks.shape[1] != scene.num_points:
                    raise GrabsError(f"pseudo masks of {scene.scene_id} cover {masks.shape[1]} points, "
                                     f"the scene has {scene.num_points}")
            if len(masks):
                out[scene.scene_id] = masks
        return out

    def _init_from(self, path: Path) -> None:
        """`seg.init_from`: a segmentation bundle's weights start this run (fine-tuning); its network
        must be the one `seg.backbone` and `seg.head` build. A resumed run's checkpoint replaces them."""
        if path.is_dir():
            path = path / "checkpoints" / "seg.pt"
        payload = read_seg_payload(path)
        state = payload["model"]
        if self.model.colour:    # a geometry-only bundle: its stem takes the colour inputs with zero weights
            state = with_colour_inputs(state, self.model.backbone.in_dim)
        load_weights(self.model, state, path, "segmentation (seg.init_from)")

    def _state(self) -> dict:
        return {"model": self.model, "optimiser": self.optimiser, "scaler": self.scaler}

    def _save(self, epoch: int, step: int) -> None:
        save_train_state(self.ckpt_dir / "seg_last.pt", f"{SEG_FORMAT}-state", self._state(), epoch=epoch, step=step)

    def _resume(self) -> tuple[int, int]:
        state = resume_train_state(self.ckpt_dir / "seg_last.pt", f"{SEG_FORMAT}-state", self._state(), ("epoch", "step"))
        return (0, 0) if state is None else (int(state["epoch"]), int(state["step"]))

    def train(self) -> dict:
        s = self.cfg.seg
        epochs, bs = int(s.epochs), int(s.batch_size)
        start_epoch, step = self._resume()
        if self.ranks.is_main:
            self.logger.truncate("seg", start_epoch)     # epochs after the checkpoint are trained again
        net = self.ranks.wrap(self.model)  # after loading: DDP starts every rank from rank 0's weights
        by_id = {sc.scene_id: sc for sc in self.scenes}
        metrics: dict = {}
        t_start = time.perf_counter()
        bar = tqdm(range(start_epoch, epochs), desc="seg", disable=not self.cfg.run.progress,
                   initial=start_epoch, total=epochs)
        for epoch in bar:
            rng = np.random.default_rng(derive_seed(network_seed(self.cfg), "seg-epoch", epoch))
            # the head draws its attention subsets from torch's global generator: seeding it per
            # epoch makes a resumed run identical to an uninterrupted one
            torch.manual_seed(derive_seed(network_seed(self.cfg), "seg-epoch-torch", epoch))
            targets = self.targets()
            if not targets:
                raise GrabsError("no scene has a pseudo mask yet; let `train rl` run longer")
            if epoch == start_epoch and self.ranks.is_main:
                record_config(self.run_dir, self.cfg, SEG_FINAL)   # the run has started
            order = [sorted(targets)[i] for i in rng.permutation(len(targets))]
            self.model.train()
            t0, losses, n_seen = time.perf_counter(), [], 0
            n_batches = math.ceil(len(order) / bs)
            for b in range(0, len(order), bs):
                ids = order[b:b + bs]
                # the whole global batch is augmented on every rank (one random stream), then shared
                augmented = dict(zip(ids, (augment_points(by_id[i].points, rng, s.augment) for i in ids)))
                mine = self.ranks.shard(ids)
                share = 1.0 if mine else 0.0   # a batch smaller than the world leaves a rank a stand-in scene
                mine = mine or ids[:1]
                points = to_device([torch.from_numpy(augmented[i]) for i in mine], self.device)
                tgt = to_device([torch.from_numpy(targets[i]) for i in mine], self.device)
                colours = [torch.from_numpy(by_id[i].colors) for i in mine] if self.model.colour else None
                for group in self.optimiser.param_groups:
                    group["lr"] = float(s.lr) * lr_factor(str(s.schedule), (epoch + (b // bs + 1) / n_batches) / epochs)
                with autocast(self.device, self.amp):
                    loss = self.criterion(net(points, colours), tgt, self.ranks, share)
                self.optimiser.zero_grad(set_to_none=True)
                scaled_step(loss["loss"], self.optimiser, self.scaler, self.model.parameters(), float(s.grad_clip))
                losses.append({k: v.item() for k, v in loss.items() if k in ("loss", "loss_ce", "loss_bce", "loss_dice")})
                n_seen += len(ids)
                step += 1
            seconds = time.perf_counter() - t0
            # each rank's loss is its share of the global mean: their average is the global loss
            metrics = self.ranks.mean_over_ranks({k: float(np.mean([l[k] for l in losses])) for k in losses[0]})
            metrics.update(scenes=len(targets), masks=int(sum(len(m) for m in targets.values())),
                           scenes_per_second=n_seen / seconds, lr=self.optimiser.param_groups[0]["lr"])
            bar.set_postfix(loss=f"{metrics['loss']:.3f}")
            if self.ranks.is_main:
                self.logger.log("seg", epoch + 1, **metrics)
                if (epoch + 1) % int(s.checkpoint_every) == 0 or epoch + 1 == epochs:
                    self._save(epoch + 1, step)
        if start_epoch >= epochs:
            metrics["resumed_finished"] = 1
        return {"epochs": epochs, "resumed_from_epoch": start_epoch, "train_seconds": time.perf_counter() - t_start,
                **metrics}

    def bundle(self) -> Path:
        return write_seg_bundle(self.ckpt_dir / "seg.pt", self.cfg, self.model, str(self.cfg.seg.targets))


def train_seg(cfg: DictConfig, run_dir: Path) -> dict:
    """Train, write the bundle, evaluate on `seg.evaluation.split` (rank 0 only under torchrun)."""
    trainer = SegTrainer(cfg, run_dir)
    summary = trainer.train()
    if not trainer.ranks.is_main:
        return summary
    summary["checkpoint"] = str(trainer.bundle())
    result = evaluate_model(trainer.model, cfg.data, str(cfg.seg.evaluation.split), int(cfg.seed),
                            int(cfg.seg.evaluation.min_points), progress=bool(cfg.run.progress),
                            pictures=run_dir / "pictures")
    write_seg_eval(result, run_dir / "seg_eval", method_label(str(cfg.seg.targets)))
    trainer.logger.truncate("seg_test", int(cfg.seg.epochs) - 1)     # a finished run started again: one row
    trainer.logger.log("seg_test", int(cfg.seg.epochs), **{k: result[k] for k in ("AP", "AP50", "AP25")})
    trainer.logger.close()
    summary.update({k: result[k] for k in ("AP", "AP50", "AP25")})
    return summary
