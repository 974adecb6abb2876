"""`python -m src.train rl`: stage 2, the container agents trained with PPO (paper §3.3).

One iteration = one training scene: a full reset puts `rl.n_agents` agents in their blocks, a
rollout of `rl.max_steps` steps collects their moves (agents that end early restart in place),
every positive verdict's candidate mask goes into the pseudo-mask buffer, then PPO (clipped
surrogate, GAE) updates the policy and the backbone it reads (paper eq. 1). `policy=random`
collects the same way and updates nothing (ablation (3)). With `rl.joint=true` (or
`python -m src.train joint`) a segmentation step on the buffer's masks follows every PPO
update through the same backbone, as in the paper's joint training.

Logged per iteration (`logs/rl.csv`): mean reward, success rate, episode length, masks in the
buffer, and — a diagnostic only, never used for training or selection — the fraction of the
iteration's positive masks matching a ground-truth instance at IoU 0.5 (`gt_precision`).
The buffer is flushed, then the checkpoint written, every `rl.checkpoint_every` iterations; a
run started again with the same `run.name` resumes from it.

Scenes: the trainer reads each rollout's scene off the rollout (`visit`, `scene_index`) through
one `SceneFeed`, which loads it once per visit (shared with the env and the actor when they run in
this process) and shows it to the backbone; the masks come from the rollout and that scene alone.

Devices: the env and its scene data stay on the CPU; the backbone, the actor-critic, PPO and GAE
run on `device` (forward passes under `autocast(device, amp)`, fp16 with a loss scaler). The
policy reads its observations there and hands its actions back to the env on the CPU, where they
are drawn (`rollout_scene`); every random draw stays on the CPU RNGs, checkpointed as before.
"""
from __future__ import annotations

import time
from pathlib import Path

import torch
from omegaconf import DictConfig, OmegaConf
from segmentation.build import build_backbone
from tqdm import tqdm

from envs.build import make_env
from envs.container_env import ContainerEnv
from src.rl.reward import build_reward_service
from policies.build import build_actor_critic
from policies.scene_encoder import SceneEncoder
from policies.scene_policy import SceneFeed
from src.core.device import autocast, grad_scaler, precision, resolve_device, scaled_step, to_device
from src.data.datasets import SceneSequence, training_scenes
from src.rl.checkpoint import resume_rl_state, rl_checkpoint_path, save_rl_state
from src.core.errors import GrabsError
from src.masks.buffer import PseudoMaskBuffer
from src.rl.rollout import keep_transitions, mask_matches_gt, positive_masks, rollout_scene, rollout_stats
from src.core.run_dir import check_config, record_config
from src.core.run_logger import RunLogger
from src.core.train_state import TORCH_RNG
from src.core.seeding import derive_seed, make_rng




class RLTrainer:
    """Owns the env, the actor-critic (`cfg.policy`'s, or what `actor_critic()` returns), PPO and the buffer of one run directory."""

    def __init__(self, cfg: DictConfig, run_dir: Path, scenes: list | None = None, service=None, actor_critic=None):
        self.cfg, self.run_dir, rl = cfg, Path(run_dir), cfg.rl
        self.ckpt = rl_checkpoint_path(self.run_dir)
        check_config(self.run_dir, cfg)                  # a resumed run keeps its config
        self.device, self.amp = resolve_device(cfg.device), precision(cfg.amp)
        torch.manual_seed(derive_seed(int(cfg.seed), "rl-init"))
        self.scenes = SceneSequence(scenes if scenes is not None else training_scenes(cfg))
        self.workers = int(rl.collector.workers)      # >= 1 (src/core/config_ranges.py)
        if self.workers == 1:
            self.service = service if service is not None else build_reward_service(cfg, rl.prior_checkpoint)
            self.env = make_env(cfg, self.scenes, self.service)
        else:     # the workers hold the envs and services
            self.service, self.env = None, None
        self.collection = None
        self.backbone = to_device(build_backbone(cfg.seg.backbone), self.device)   # initialised on the CPU RNG, then moved
        self.encoder = SceneEncoder(self.backbone, share_grad_pass=True)   # actor + critic: one backbone pass per minibatch
        self.feed = SceneFeed(self.scenes, self.encoder)   # each rollout's scene, for the encoder and the masks
        self.actor, self.critic = actor_critic() if actor_critic else build_actor_critic(cfg.policy, self.encoder)
        self.actor, self.critic = to_device(self.actor, self.device), to_device(self.critic, self.device)
        self.trainable = any(True for _ in self.actor.parameters())   # a parameter-free policy has nothing to train
        if self.trainable:
            from torchrl.objectives import ClipPPOLoss
            from torchrl.objectives.value import GAE

            p = rl.ppo
            self.gae = GAE(gamma=float(p.gamma), lmbda=float(p.gae_lambda), value_network=self.critic, device=self.device)
            self.loss = ClipPPOLoss(self.actor, self.critic, clip_epsilon=float(p.clip), entropy_coeff=float(p.entropy_coef),
                                    critic_coeff=float(p.critic_coef), device=self.device)
            self.optimiser = torch.optim.Adam(self.loss.parameters(), lr=float(p.lr))
            self.scaler = grad_scaler(self.device, self.amp)    # fp16 on CUDA only; passes through otherwise
        self.buffer = PseudoMaskBuffer(self.run_dir / "pseudo_masks", capacity=int(rl.buffer.capacity),
                                       max_scene_points=int(rl.buffer.max_scene_points),
                                       merge_iou=float(rl.masks.merge_iou), containment=float(rl.masks.containment))
        self.rng = make_rng(int(cfg.seed), "rl-drop")
        self.joint = None
        if bool(rl.joint):
            if not self.trainable:
                raise GrabsError("joint training needs a trained policy (policy=transformer or pointnet), not policy=random")
            from src.rl.joint import JointSegmentation

            self.joint = JointSegmentation(cfg, self.backbone, self.buffer.reader(int(cfg.rl.masks.min_hits)), make_rng(int(cfg.seed), "rl-joint"))
        self.logger = RunLogger.for_run(self.run_dir, cfg)
        self.iteration = 0

    # --- checkpoints ---------------------------------------------------------------------------
    def _state(self) -> dict:
        """What the checkpoint restores into: the networks, optimisers, scalers and generators."""
        parts = {"actor": self.actor}
        if self.trainable:
            parts.update(critic=self.critic, optimiser=self.optimiser, scaler=self.scaler)
        if self.joint is not None:
            parts.update(seg_model=self.joint.model, seg_optimiser=self.joint.optimiser, seg_scaler=self.joint.scaler)
        return parts | {"rng": self.rng, "torch_rng": TORCH_RNG}

    def save(self) -> None:
        self.buffer.flush()
        # with workers the envs are theirs, rebuilt from the iteration count: `env` is then a new env's state
        env = ContainerEnv.initial_state(int(self.cfg.seed)) if self.env is None else self.env.base_env.checkpoint_state()
        save_rl_state(self.ckpt, self._state(), iteration=self.iteration, env=env,
                      config=OmegaConf.to_container(self.cfg, resolve=True), buffer_total=self.buffer.total)

    def resume(self) -> bool:
        state = resume_rl_state(self.ckpt, self._state())
        if state is None:
            return False
        self.iteration = int(state["iteration"])
        if self.env is not None:
            self.env.base_env.restore_state(state["env"])
        self.buffer.rollback(int(state["buffer_total"]))   # a kill between flush and checkpoint
        return True

    # --- one iteration -------------------------------------------------------------------------
    def collect(self):
        """Reset to the next scene and roll out; returns the [A, T] rollout."""
        return rollout_scene(self.env, self.actor, self.feed, int(self.cfg.rl.max_steps), self.device, self.amp)

    def make_collection(self, first_visit: int, workers: int):
        """The collector workers (`src/rl/collection.py`) from global visit `first_visit`."""
        from src.rl.collection import SceneCollection

        return SceneCollection(self.cfg, self.actor, self.feed if self.trainable else None, self.scenes,
                               workers, first_visit, int(self.cfg.rl.iterations))

    def collect_batch(self) -> list:
        """The next rollouts [A, T], in visit order: one from the env here, or one per collector worker."""
        if self.workers == 1:
            return [self.collect()]
        if self.collection is None:
            self.collection = self.make_collection(self.iteration, self.workers)
        return [rollout for _, rollout in self.collection.next_batch()]

    def store_positives(self, rollout, scene) -> tuple[int, int]:
        """The positive masks of `rollout` on its `scene` -> buffer; returns (positives, of which
        match a GT instance)."""
        found = positive_masks(rollout, scene)
        matched = 0
        for indices, score in found:
            self.buffer.add(scene.scene_id, scene.num_points, indices, score, self.iteration)
            matched += mask_matches_gt(indices, scene.instance)      # diagnostic only
        return len(found), matched

    def update(self, rollout) -> dict:
        """PPO epochs over the rollout's kept transitions (GAE and minibatches on the device);
        returns mean losses."""
        p = self.cfg.rl.ppo
        data = to_device(rollout, self.device)
        with torch.no_grad(), autocast(self.device, self.amp):
            self.gae(data)
        keep = keep_transitions(rollout, float(p.drop_failed_fraction), self.rng, int(p.drop_failed_min))  # on the CPU
        flat = data[to_device(keep, self.device)]
        n, mb = flat.shape[0], int(p.minibatch_size)
        sums: dict[str, float] = {}
        steps = 0
        for _ in range(int(p.epochs)):
            order = to_device(torch.randperm(n), self.device)     # drawn on the CPU RNG
            for start in range(0, n, mb):
                with autocast(self.device, self.amp):
                    out = self.loss(flat[order[start:start + mb]])
                total = out["loss_objective"] + out["loss_critic"] + out["loss_entropy"]
                self.optimiser.zero_grad()
                scaled_step(total, self.optimiser, self.scaler, self.loss.parameters(), float(p.grad_clip))
                for k in ("loss_objective", "loss_critic", "loss_entropy"):
                    sums[k] = sums.get(k, 0.0) + float(out[k].detach())
                steps += 1
        self.encoder.invalidate()
        return {k: v / max(steps, 1) for k, v in sums.items()} | {"transitions": n}

    def train(self) -> dict:
        rl = self.cfg.rl
        if self.resume():
            print(f"resumed from {self.ckpt} at iteration {self.iteration} ({len(self.buffer)} buffer entries)")
        self.logger.truncate("rl", self.iteration)       # iterations after the checkpoint are run again
        record_config(self.run_dir, self.cfg)             # the run has started
        total = int(rl.iterations)
        bar = tqdm(total=total, initial=self.iteration, desc="rl", disable=not self.cfg.run.progress)
        t0, positives, matched = time.time(), 0, 0
        last = {}
        try:
            while self.iteration < total:
                due = False
                for rollout in self.collect_batch():     # checkpoints fall between batches
                    if self.iteration >= total:
                        break
                    scene = self.feed.show(rollout)         # the rollout's scene, shown to the encoder for the update
                    if self.joint is not None:
                        self.joint.remember(scene)
                    stats = rollout_stats(rollout)
                    found, ok = self.store_positives(rollout, scene)
                    if not scene.instance.any():    # an unlabelled scan (data=scans): no diagnostic
                        ok = float("nan")
                    positives, matched = positives + found, matched + ok
                    losses = self.update(rollout) if self.trainable else {}
                    if self.joint is not None:
                        losses |= self.joint.step()
                    self.iteration += 1
                    last = dict(mean_reward=stats.mean_reward, success_rate=stats.success_rate,
                                episode_length=stats.mean_episode_length, positives=found,
                                gt_precision=ok / found if found else float("nan"), buffer_masks=self.buffer.n_masks(),
                                buffer_entries=len(self.buffer), scene=scene.scene_id,
                                seconds=time.time() - t0, **losses)
                    self.logger.log("rl", self.iteration, **last)
                    bar.update(1)
                    bar.set_postfix(reward=f"{stats.mean_reward:.2f}", success=f"{stats.success_rate:.2f}",
                                    masks=last["buffer_masks"])
                    due |= self.iteration % int(rl.checkpoint_every) == 0 or self.iteration == total
                if self.collection is not None and self.trainable:
                    self.collection.sync_weights()
                if due:
                    self.save()
        finally:
            if self.collection is not None:
                self.collection.close()
                self.collection = None
        bar.close()
        self.buffer.close()          # flushed, and the folder released for the next writer
        self.logger.close()
        extra = {}
        if self.joint is not None:
            from segmentation.bundle import write_seg_bundle

            extra["seg_checkpoint"] = str(write_seg_bundle(self.run_dir / "checkpoints" / "seg.pt", self.cfg,
                                                           self.joint.model, "pseudo"))
        return extra | {"iterations": self.iteration, "buffer_masks": self.buffer.n_masks(),
                "pseudo_masks": str(self.buffer.root), "positives_this_session": positives,
                "gt_precision_this_session": matched / positives if positives else float("nan")}


def train_rl(cfg: DictConfig, run_dir: Path) -> dict:
    return RLTrainer(cfg, run_dir).train()
