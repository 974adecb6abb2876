"""Joint training (paper §3.3, authors' code): the segmentation branch learns from the buffer's
pseudo masks while PPO runs, through the same backbone object the policy reads.

After every PPO update the RL loop calls `step()`: one AdamW step of the Mask3D loss on up to
`seg.batch_size` scenes that already hold masks (the scenes the agents have visited). The two
losses take separate optimiser steps on the shared backbone (AdamW for segmentation as the
paper's Mask3D head, Adam for PPO; docs/design.md §3); summing them into one step would tie both to one learning rate.

The step runs on the config's `device` with its forward and loss under `amp` (as `train seg`).
The whole segmentation model, the shared backbone included, is put on that device; where the RL
trainer has already put the backbone there this moves nothing (`Module.to` keeps the parameter
objects, so optimisers built over them stay valid).
"""
from __future__ import annotations

import numpy as np
import torch
from omegaconf import DictConfig

from segmentation.augment import augment_points
from segmentation.backbone import SparseUNet
from segmentation.build import build_criterion, build_model
from src.core.device import autocast, grad_scaler, precision, resolve_device, scaled_step, to_device
from src.data.scene import Scene
from src.masks.store import PseudoMaskStore


class JointSegmentation:
    def __init__(self, cfg: DictConfig, backbone: SparseUNet, store: PseudoMaskStore, rng: np.random.Generator):
        self.cfg, self.store, self.rng = cfg, store, rng
        self.device, self.amp = resolve_device(cfg.device), precision(cfg.amp)
        # the head is built on the CPU (its init draws are device independent), then backbone and
        # head go to the run's device together
        self.model = to_device(build_model(cfg.seg, cfg.data, backbone=backbone), self.device)
        self.criterion = build_criterion(cfg.seg.loss)
        self.optimiser = torch.optim.AdamW(self.model.parameters(), lr=float(cfg.seg.lr),
                                           weight_decay=float(cfg.seg.weight_decay))
        self.scaler = grad_scaler(self.device, self.amp)  # fp16 on CUDA only; a pass-through otherwise
        self.scenes: dict[str, Scene] = {}     # visited scenes by id (their points feed the steps)

    def remember(self, scene: Scene) -> None:
        self.scenes[scene.scene_id] = scene

    def step(self) -> dict:
        """One segmentation step on scenes with masks; seg_loss NaN (no step) when none has a mask yet."""
        self.store.refresh()                          # the buffer's last flush
        ids = [i for i in self.store.scene_ids() if i in self.scenes]
        if not ids:
            return {"seg_loss": float("nan")}
        pick = self.rng.choice(len(ids), size=min(len(ids), int(self.cfg.seg.batch_size)), replace=False)
        points, targets = [], []
        for j in sorted(pick):
            scene = self.scenes[ids[j]]
            masks, _ = self.store.load(scene.scene_id)
            points.append(torch.from_numpy(augment_points(scene.points, self.rng, self.cfg.seg.augment)))
            targets.append(torch.from_numpy(masks))
        points, targets = to_device(points, self.device), to_device(targets, self.device)
        self.model.train()
        with autocast(self.device, self.amp):
            loss = self.criterion(self.model(points), targets)
        self.optimiser.zero_grad(set_to_none=True)
        scaled_step(loss["loss"], self.optimiser, self.scaler, self.model.parameters(), float(self.cfg.seg.grad_clip))
        return {"seg_loss": float(loss["loss"].detach())}
