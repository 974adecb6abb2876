"""Stage-1 training: f_R, then f_G on f_R-canonicalised inputs, then (diffusion) the latent denoiser.

Each stage checkpoints atomically every `prior.checkpoint_every` iterations into the run
directory and resumes from there when the same run (`run.name=`) is started again. The final
bundle `checkpoints/prior.pt` holds every trained network and the config that built them.

Under `torchrun --nproc-per-node N` each step's batch of `prior.batch_size` (a multiple of N) is
drawn as in one process, rank r trains on rows r, r + N, ... and DistributedDataParallel averages
the gradients, so the step is the one-process step (src/core/distributed.py). The VAE's posterior
noise is drawn for the whole batch and shared out the same way. Only rank 0 validates and writes.
"""
from __future__ import annotations

import time
from pathlib import Path

import numpy as np
import torch
from omegaconf import DictConfig, OmegaConf
from tqdm import tqdm

from priors.build import build_diffusion, build_orientation, build_shape_prior
from priors.bundle import PRIOR_FORMAT, bundle_path, read_prior_payload, save_prior_bundle
from priors.rotation import canonicalise
from priors.training_data import PriorBatchSampler
from priors.verdict_settings import VerdictSettings
from src.core import distributed
from src.core.checkpoint import load_checkpoint, load_weights
from src.core.config import repo_path
from src.core.device import autocast, grad_scaler, precision, resolve_device, scaled_step, to_device
from src.core.errors import GrabsError
from src.core.run_dir import check_config, record_config
from src.core.run_logger import RunLogger
from src.core.train_state import resume_train_state, save_train_state
from src.core.seeding import derive_seed
from src.stages.prior_recipes import StageLoss, StageRecipe, TrainClock, due, recipe_for, stage_hooks

STAGE_FORMAT = f"{PRIOR_FORMAT}-stage"   # a stage checkpoint of a run (the trainer's; the bundle is priors/bundle.py)
STAGE_KEYS = ("stage", "iteration", "model", "optimiser", "numpy_rng", "torch_rng")   # a stage checkpoint
STAGES = ("orientation", "generative", "diffusion")


def prior_final(cfg: DictConfig) -> tuple[str, ...]:
    """Keys applied afresh when the bundle is written (the verdict's settings and its latent
    reference) or it is evaluated: a resumed run may change them, the verdict's only while no
    validation during training has used them."""
    return ("prior.evaluation.*",) if int(cfg.prior.validation.every) else ("prior.objectness.*", "prior.evaluation.*")


class PriorTrainer:
    """Owns the networks, the sampler and the stage loops of one run directory."""

    def __init__(self, cfg: DictConfig, run_dir: Path):
        self.cfg, self.run_dir = cfg, Path(run_dir)
        self.ckpt_dir = self.run_dir / "checkpoints"
        check_config(self.run_dir, cfg, prior_final(cfg))   # a resumed run keeps its config
        self.sampler = PriorBatchSampler(cfg.data, cfg.prior, int(cfg.seed), "train", cfg.data.cache_dir)
        torch.manual_seed(derive_seed(int(cfg.seed), "prior-init"))  # same seed, same initial weights
        self.orientation = build_orientation(cfg.prior)
        self.shape_prior = build_shape_prior(cfg.prior)
        self.diffusion = build_diffusion(cfg.prior) if cfg.prior.kind == "diffusion" else None
        if cfg.prior.init_from:
            self._init_from(repo_path(str(cfg.prior.init_from)))
        self.device, self.amp = resolve_device(cfg.device), precision(cfg.amp)
        for network in (self.orientation, self.shape_prior, self.diffusion):
            if network is not None:
                network.to(self.device)
        self.ranks = distributed.current()
        self.logger = RunLogger.for_run(self.run_dir, cfg) if self.ranks.is_main else None
        self._validation = None  # built on first use: VerdictValidation of prior.validation
        self._recipes: dict = {}

    def _init_from(self, path: Path) -> None:
        """`prior.init_from`: the weights of `prior.init_networks` (orientation: f_R, generative:
        f_G) from an existing bundle with the same networks start this run."""
        path = bundle_path(path)
        networks = [str(n) for n in self.cfg.prior.init_networks]
        unknown = sorted(set(networks) - {"orientation", "generative"})
        if unknown or not networks:
            raise GrabsError(f"prior.init_networks must list orientation and/or generative, got {networks}")
        payload = read_prior_payload(path, [{"orientation": "orientation", "generative": "shape_prior"}[n] for n in networks])
        if "orientation" in networks:
            load_weights(self.orientation, payload["orientation"], path, "orientation")
        if "generative" in networks:
            load_weights(self.shape_prior, payload["shape_prior"], path, "shape prior")

    def validation(self):
        """The fixed validation set of `prior.validation` (None when `every` is 0)."""
        v = self.cfg.prior.validation
        if int(v.every) <= 0:
            return None
        if self._validation is None:
            from priors.validation import VerdictValidation

            self._validation = VerdictValidation(self.cfg.data, self.cfg.prior, int(self.cfg.seed), int(v.objects_per_class),
                                                 int(v.non_objects_per_kind), self.cfg.data.cache_dir, str(v.split))
        return self._validation

    def validate(self, stage: str, iteration: int, train_seconds: float) -> dict:
        """Log the verdict on the validation set (stream `validation`) against training wall time; in
        the orientation stage, f_R's yaw errors only.
        In the generative stage the latent BatchNorm is re-measured first, from a stream seeded by the
        iteration, so a resumed run logs the same numbers; training never reads those statistics."""
        metrics = self.recipe(stage).measure(self.validation(), iteration)
        self.logger.log("validation", iteration, stage=stage, train_seconds=round(train_seconds, 3), **metrics)
        return metrics

    def model_of(self, stage: str) -> torch.nn.Module:
        return {"orientation": self.orientation, "generative": self.shape_prior, "diffusion": self.diffusion}[stage]

    def recipe(self, stage: str) -> StageRecipe:
        """The stage's recipe (src/stages/prior_recipes.py), built once from the config."""
        if stage not in self._recipes:
            self._recipes[stage] = recipe_for(self, stage)
        return self._recipes[stage]

    # the loop -----------------------------------------------------------------------------------
    def train_stage(self, stage: str) -> dict:
        """Train `stage` from its checkpoint, if any, to its iterations; what its options change is in
        its recipe and hooks (src/stages/prior_recipes.py). Returns its summary."""
        recipe = self.recipe(stage)
        model, iterations, batch_size = recipe.model, recipe.iterations, recipe.batch_size
        if batch_size % self.ranks.world:
            raise GrabsError(f"the {stage} batch ({batch_size}) must be a multiple of the {self.ranks.world} processes")
        optimiser = torch.optim.Adam(model.parameters(), lr=recipe.learning_rate)
        scaler = grad_scaler(self.device, self.amp)  # fp16 on CUDA only; otherwise it passes through
        rng = np.random.default_rng(derive_seed(int(self.cfg.seed), "prior", stage))
        generator = torch.Generator().manual_seed(derive_seed(int(self.cfg.seed), "prior-torch", stage))
        path = self.ckpt_dir / f"{stage}.pt"
        parts = {"model": model, "optimiser": optimiser, "numpy_rng": rng, "torch_rng": generator}
        state = resume_train_state(path, STAGE_FORMAT, parts, STAGE_KEYS) or {}
        start = int(state.get("iteration", 0))
        for other in STAGES[: STAGES.index(stage)]:  # earlier stages are frozen inputs
            if self.model_of(other) is not None:
                self.model_of(other).eval().requires_grad_(False)
        model.train().requires_grad_(True)
        if self.ranks.is_main:                           # iterations after the checkpoint are trained again
            self.logger.truncate(stage, start)
            self.logger.truncate("validation", start if start else -1, stage=stage)   # step 0 is validated again
            record_config(self.run_dir, self.cfg, prior_final(self.cfg))   # the stage has started
        clock = TrainClock(float(state.get("train_seconds", 0.0)))   # training wall seconds over every start
        hooks = stage_hooks(self, recipe, state, clock)   # weight average, validation
        step_loss = self.ranks.wrap(StageLoss(recipe))  # after resuming: DDP starts from rank 0's weights
        every, log_every = int(self.cfg.prior.checkpoint_every), int(self.cfg.prior.log_every)
        metrics: dict = {}
        t0 = time.perf_counter()
        bar = tqdm(range(start, iterations), desc=f"prior/{stage}", disable=not self.cfg.run.progress,
                   initial=start, total=iterations)
        for hook in hooks:
            hook.begin(start)
        clock.restart()
        for it in bar:
            weights = recipe.prepare(it, optimiser)   # the schedules: sampler, lr and loss weights of this step
            batch = recipe.draw(rng, generator)
            if self.ranks.enabled:  # every rank drew the same batch: its share of the rows
                batch = {k: v[self.ranks.rank::self.ranks.world] for k, v in batch.items()}
            with autocast(self.device, self.amp):
                loss, metrics = step_loss(to_device(batch, self.device), generator, weights)
            optimiser.zero_grad(set_to_none=True)
            scaled_step(loss, optimiser, scaler, model.parameters(), float(self.cfg.prior.grad_clip))
            step = it + 1
            if due(step, log_every, iterations):
                metrics = self.ranks.mean_over_ranks(metrics) | recipe.logged(optimiser)
                if self.ranks.is_main:
                    self.logger.log(stage, step, **metrics)
                bar.set_postfix(loss=f"{metrics['loss']:.4f}")
            for hook in hooks:
                hook.after_step(step)
            if self.ranks.is_main and due(step, every, iterations):
                save_train_state(path, STAGE_FORMAT, parts, stage=stage, iteration=step, train_seconds=clock.lap(),
                                 **{k: v for h in hooks for k, v in h.state().items()})
        if start >= iterations and path.exists():
            load_weights(model, load_checkpoint(path, STAGE_FORMAT, STAGE_KEYS)["model"], path, stage)
        ended = {k: v for hook in hooks for k, v in hook.end().items()}   # the average, then the best validated
        metrics |= recipe.end()
        model.eval()
        return {"iterations": iterations, "resumed_from": start, "seconds": time.perf_counter() - t0, **ended, **metrics}

    def calibrate_latent_norm(self, iteration: int | None = None) -> int:
        """`prior.latent_norm=batch`: the latent BatchNorm statistics of the final f_G, measured on
        `prior.latent_norm_batches` training batches like the last ones (full clutter, f_R-canonicalised),
        from their own seeded stream, so a resumed or repeated run gets the same statistics.
        `iteration` (validation during training) seeds a stream of its own per iteration."""
        if self.shape_prior.mu_norm is None:
            return 0
        tag = ("latent-norm",) if iteration is None else ("latent-norm", int(iteration))
        rng = np.random.default_rng(derive_seed(int(self.cfg.seed), "prior", *tag))
        generator = torch.Generator().manual_seed(derive_seed(int(self.cfg.seed), "prior-torch", *tag))
        batch_size = int(self.cfg.prior.batch_size)

        def clouds():
            for _ in range(int(self.cfg.prior.latent_norm_batches)):
                observed = self.sampler.batch(batch_size, rng, generator, with_sdf=False, negatives=True)["observed"]
                observed = observed.to(self.device)
                with torch.no_grad():
                    yield canonicalise(observed, self.orientation(observed))

        return self.shape_prior.calibrate_latent_norm(clouds())

    def latent_reference(self):
        """`prior.objectness.latent_check.enabled`: the typical-latent reference of the trained
        networks (priors/latent_reference.py), else None."""
        lc = self.cfg.prior.objectness.latent_check
        if not bool(lc.enabled):
            return None
        from priors.latent_reference import fit_reference
        from priors.objectness import ObjectnessJudge

        judge = ObjectnessJudge(self.orientation, self.shape_prior,   # the prior's own verdict: no reward checks
                                VerdictSettings.from_config(self.cfg.prior, self.cfg.data), self.diffusion)
        judge.service.seed = int(self.cfg.seed)
        return fit_reference(judge.service, self.sampler, int(lc.objects_per_class), int(self.cfg.seed),
                             float(self.cfg.prior.orientation.max_tilt_deg), int(lc.k), float(lc.quantile))

    def bundle_if_changed(self) -> Path:
        """`bundle()`, unless the existing bundle is newer than every stage checkpoint and was written
        from the same prior and data config and seed (a finished run started again keeps its
        bundle, so evaluations of it stay current)."""
        path = self.ckpt_dir / "prior.pt"
        stages = [self.ckpt_dir / f"{s}.pt" for s in self.cfg.prior.stages]
        if path.exists() and all(p.exists() and p.stat().st_mtime <= path.stat().st_mtime for p in stages):
            try:
                old = read_prior_payload(path)
            except GrabsError:
                old = None
            if old is not None and old.get("seed") == int(self.cfg.seed) and \
                    old.get("prior_cfg") == OmegaConf.to_container(self.cfg.prior, resolve=True) and \
                    old.get("data_cfg") == OmegaConf.to_container(self.cfg.data, resolve=True):
                return path
        return self.bundle()

    def bundle(self) -> Path:
        """Write `checkpoints/prior.pt`: every network, the latent reference (if configured) and
        the config sections that built them."""
        return save_prior_bundle(self.ckpt_dir / "prior.pt", self.cfg.prior.kind, self.cfg.prior, self.cfg.data, self.cfg.seed,
                                 self.orientation, self.shape_prior, self.diffusion, self.latent_reference())


def train_prior(cfg: DictConfig, run_dir: Path) -> dict:
    """Train the configured stages (`prior.stages`) in order and write the bundle."""
    if cfg.prior.kind == "oracle":
        raise GrabsError("prior=oracle has nothing to train: it answers from ground truth (diagnostics only)")
    if cfg.prior.pretrained:
        print(f"[prior] prior.pretrained={cfg.prior.pretrained} is what the pipeline uses; `train prior` trains a new "
              "prior regardless")
    trainer = PriorTrainer(cfg, run_dir)
    summary: dict = {}
    for stage in cfg.prior.stages:
        if stage not in STAGES:
            raise GrabsError(f"unknown prior stage '{stage}'; valid: {', '.join(STAGES)}")
        result = trainer.train_stage(stage)
        summary.update({f"{stage}_{k}": v for k, v in result.items()})
    if not trainer.ranks.is_main:
        return summary
    summary["checkpoint"] = str(trainer.bundle_if_changed())
    trainer.logger.close()
    return summary
