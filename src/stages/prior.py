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
from torch import nn
from tqdm import tqdm

from priors.build import build_diffusion, build_orientation, build_shape_prior
from priors.bundle import PRIOR_FORMAT, bundle_path, read_prior_payload, save_prior_bundle
from priors.orientation import angles_from_sin_cos, orientation_loss
from priors.symmetry import symmetric_targets
from priors.rotation import canonicalise, euler_to_matrix, wrap_angle
from priors.shape_prior import kl_divergence, sdf_loss
from priors.training_data import PriorBatchSampler
from priors.verdict_settings import VerdictSettings
from src.core import distributed
from src.core.checkpoint import load_checkpoint, load_weights, save_checkpoint
from src.core.config import repo_path
from src.core.device import autocast, grad_scaler, precision, resolve_device, scaled_step, to_device
from src.core.errors import GrabsError
from src.core.run_dir import check_config, record_config
from src.core.run_logger import RunLogger
from src.core.seeding import derive_seed
from src.core.weight_average import copy_average_into, make_average, weights_of
from src.stages.prior_selection import BestValidated

STAGE_FORMAT = f"{PRIOR_FORMAT}-stage"   # a stage checkpoint of a run (the trainer's; the bundle is priors/bundle.py)
STAGE_KEYS = ("stage", "iteration", "model", "optimiser", "numpy_rng", "torch_rng")   # a stage checkpoint
STAGES = ("orientation", "generative", "diffusion")


def prior_final(cfg: DictConfig) -> tuple[str, ...]:
    """Keys applied afresh when the bundle is written (the verdict's settings and its latent
    reference) or it is evaluated: a resumed run may change them, the verdict's only while no
    validation during training has used them."""
    return ("prior.evaluation.*",) if int(cfg.prior.validation.every) else ("prior.objectness.*", "prior.evaluation.*")


def _stage_settings(cfg: DictConfig, stage: str) -> tuple[int, float, int]:
    p = cfg.prior
    if stage == "orientation":
        return int(p.orientation.iterations), float(p.orientation.lr), int(p.orientation.batch_size)
    if stage == "generative":
        return int(p.iterations), float(p.lr), int(p.batch_size)
    return int(p.diffusion.iterations), float(p.diffusion.lr), int(p.batch_size)


def warmup_factor(iteration: int, warmup: int) -> float:
    """0 for the first quarter of `warmup` iterations, then linear up to 1 at `warmup`
    (always 1 when `warmup` is 0)."""
    if warmup <= 0:
        return 1.0
    hold = warmup // 4
    return float(min(1.0, max(0.0, (iteration - hold) / max(1, warmup - hold))))


def _to_frame_of(queries: torch.Tensor, true_angles: torch.Tensor, pred_angles: torch.Tensor) -> torch.Tensor:
    """Queries (B, Q, 3) of the true canonical frame, expressed in the f_R-canonicalised frame."""
    r_true, r_pred = euler_to_matrix(true_angles), euler_to_matrix(pred_angles)
    return queries @ (r_pred.transpose(-1, -2) @ r_true).transpose(-1, -2)


class _StageLoss(nn.Module):
    """One stage's training loss as a module over the trained network, so that DDP can wrap it."""

    def __init__(self, trainer: "PriorTrainer", stage: str):
        super().__init__()
        self.model, self.stage, self._trainer = trainer.model_of(stage), stage, trainer

    def forward(self, batch: dict, generator: torch.Generator, kl_factor: float):
        return self._trainer._loss(self.stage, batch, generator, kl_factor)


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
        The latent BatchNorm is re-measured first, from a stream seeded by the iteration, so a
        resumed run logs the same numbers; training never reads those statistics."""
        validation = self.validation()
        if stage == "generative":
            strength, self.sampler.clutter_strength = self.sampler.clutter_strength, 1.0
            self.calibrate_latent_norm(iteration)
            self.sampler.clutter_strength = strength
        if stage == "orientation":  # f_G is not trained yet: f_R's yaw error alone
            metrics = validation.measure_orientation(self.orientation)
        else:
            metrics = validation.measure(self.orientation, self.shape_prior, self.diffusion if stage == "diffusion" else None)
        self.logger.log("validation", iteration, stage=stage, train_seconds=round(train_seconds, 3), **metrics)
        return metrics

    def model_of(self, stage: str) -> torch.nn.Module:
        return {"orientation": self.orientation, "generative": self.shape_prior, "diffusion": self.diffusion}[stage]

    # one optimisation step's loss per stage --------------------------------------------------
    def _loss(self, stage: str, batch: dict, generator: torch.Generator, kl_factor: float = 1.0) -> tuple[torch.Tensor, dict]:
        p = self.cfg.prior
        if stage == "orientation":
            sc = self.orientation.sin_cos(batch["observed"])
            pred = angles_from_sin_cos(sc)
            turns = batch.get("yaw_turns")  # our option prior.orientation.symmetric_loss (None: the paper's loss)
            loss = orientation_loss(sc, batch["angles"], batch["observed"] if p.orientation.canonical_points_loss else None,
                                    float(p.orientation.l1_weight), turns)
            error = wrap_angle(pred[:, 0] - batch["angles"][:, 0]).abs().rad2deg()
            logged = {"loss": loss.item(), "median_yaw_error_deg": error.median().item()}
            if turns is not None:  # up to each object's own turns, as the evaluation measures it
                turn_error = wrap_angle(pred[:, :1] - symmetric_targets(batch["angles"])[..., 0]).abs().rad2deg()
                logged["median_yaw_error_symmetric_deg"] = turn_error.masked_fill(~turns, 360.0).min(1).values.median().item()
            return loss, logged
        with torch.no_grad():
            pred_angles = self.orientation(batch["observed"])
            inputs = canonicalise(batch["observed"], pred_angles)
        if stage == "generative":
            mu, logvar = self.shape_prior.encode(inputs)
            if logvar is None:
                z = mu
            else:  # the whole batch's noise, this rank's rows (all of it in one process)
                r = self.ranks
                noise = torch.randn((len(mu) * r.world, mu.shape[1]), generator=generator)[r.rank::r.world]
                z = mu + noise.to(mu.device) * (0.5 * logvar).exp()
            queries = _to_frame_of(batch["queries"], batch["angles"], pred_angles)
            l_sdf = sdf_loss(self.shape_prior.sdf(z, queries), batch["sdf"], float(p.sdf_loss.far_error), float(p.sdf_loss.far_weight),
                             bool(p.sdf_loss.balance_sign))
            kl = kl_divergence(mu, logvar)
            loss = l_sdf + kl_factor * float(p.kl_weight) * kl
            return loss, {"loss": loss.item(), "sdf_l1": l_sdf.item(), "kl": kl.item()}
        with torch.no_grad():
            z0 = self.shape_prior.latent(inputs)
        loss = self.diffusion.loss(z0, inputs, generator)
        return loss, {"loss": loss.item()}

    # the loop -----------------------------------------------------------------------------------
    def train_stage(self, stage: str) -> dict:
        if stage == "diffusion" and self.diffusion is None:
            raise GrabsError("the diffusion stage needs prior=diffusion")
        model = self.model_of(stage)
        iterations, lr, batch_size = _stage_settings(self.cfg, stage)
        if batch_size % self.ranks.world:
            raise GrabsError(f"the {stage} batch ({batch_size}) must be a multiple of the {self.ranks.world} processes")
        optimiser = torch.optim.Adam(model.parameters(), lr=lr)
        scaler = grad_scaler(self.device, self.amp)  # fp16 on CUDA only; otherwise it passes through
        rng = np.random.default_rng(derive_seed(int(self.cfg.seed), "prior", stage))
        generator = torch.Generator().manual_seed(derive_seed(int(self.cfg.seed), "prior-torch", stage))
        path = self.ckpt_dir / f"{stage}.pt"
        start, clock, state = 0, 0.0, {}  # clock: training wall seconds of this stage over every start
        if path.exists():  # resume
            state = load_checkpoint(path, STAGE_FORMAT, STAGE_KEYS)
            load_weights(model, state["model"], path, stage)
            optimiser.load_state_dict(state["optimiser"])
            rng.bit_generator.state = state["numpy_rng"]
            generator.set_state(state["torch_rng"])
            start = int(state["iteration"])
            clock = float(state.get("train_seconds", 0.0))
        for other in STAGES[: STAGES.index(stage)]:  # earlier stages are frozen inputs
            if self.model_of(other) is not None:
                self.model_of(other).eval().requires_grad_(False)
        model.train().requires_grad_(True)
        # our option (0 = the paper): an EMA of the weights, which validation and the bundle use; a
        # checkpoint written without one starts it from the weights it resumes with
        average = make_average(model, float(self.cfg.prior.ema_decay))
        if average is not None and "ema" in state:
            average.load_state_dict(state["ema"])
        if self.ranks.is_main:                           # iterations after the checkpoint are trained again
            self.logger.truncate(stage, start)
            self.logger.truncate("validation", start if start else -1, stage=stage)   # step 0 is validated again
            record_config(self.run_dir, self.cfg, prior_final(self.cfg))   # the stage has started
        step_loss = self.ranks.wrap(_StageLoss(self, stage))  # after resuming: DDP starts from rank 0's weights
        every, log_every = int(self.cfg.prior.checkpoint_every), int(self.cfg.prior.log_every)
        metrics: dict = {}
        t0 = time.perf_counter()
        bar = tqdm(range(start, iterations), desc=f"prior/{stage}", disable=not self.cfg.run.progress,
                   initial=start, total=iterations)
        p = self.cfg.prior
        clutter_warmup = int(p.clutter_warmup) if stage == "generative" else 0
        kl_warmup = int(p.kl_warmup) if stage == "generative" else 0
        milestones = [int(m) for m in p.lr_milestones] if stage == "generative" else []
        validate_every = int(p.validation.every) if self.ranks.is_main else 0
        select = str(p.validation.select)
        if select not in ("last", "best"):
            raise GrabsError(f"prior.validation.select must be last or best, got {select}")
        if select == "best" and not int(p.validation.every):
            raise GrabsError("prior.validation.select=best needs validation: set prior.validation.every > 0")
        best = BestValidated(self.ckpt_dir, stage) if select == "best" and self.ranks.is_main else None
        if validate_every and start == 0:
            self.validate(stage, 0, 0.0)  # where the curve starts
            model.train()
        tick = time.perf_counter()
        for it in bar:
            # our options (0 = the paper's constant schedule): clutter and KL weight ramp in
            self.sampler.clutter_strength = warmup_factor(it, clutter_warmup)
            kl_factor = warmup_factor(it, kl_warmup)
            if milestones:  # our option: step decay of f_G's lr
                for group in optimiser.param_groups:
                    group["lr"] = lr * float(p.lr_decay) ** sum(it >= m for m in milestones)
            batch = self.sampler.batch(batch_size, rng, generator, with_sdf=stage == "generative")
            if self.ranks.enabled:  # every rank drew the same batch: its share of the rows
                batch = {k: v[self.ranks.rank::self.ranks.world] for k, v in batch.items()}
            with autocast(self.device, self.amp):
                loss, metrics = step_loss(to_device(batch, self.device), generator, kl_factor)
            optimiser.zero_grad(set_to_none=True)
            scaled_step(loss, optimiser, scaler, model.parameters(), float(self.cfg.prior.grad_clip))
            if average is not None:
                average.update_parameters(model)
            if (it + 1) % log_every == 0 or it + 1 == iterations:
                metrics = self.ranks.mean_over_ranks(metrics)
                if milestones:
                    metrics["lr"] = optimiser.param_groups[0]["lr"]
                if self.ranks.is_main:
                    self.logger.log(stage, it + 1, **metrics)
                bar.set_postfix(loss=f"{metrics['loss']:.4f}")
            if validate_every and ((it + 1) % validate_every == 0 or it + 1 == iterations):
                now = time.perf_counter()
                clock, tick = clock + now - tick, now
                with weights_of(model, average):
                    measured = self.validate(stage, it + 1, clock)
                    if best is not None:
                        best.offer(it + 1, measured, model)
                model.train()
                tick = time.perf_counter()  # validation time is not training time
            if self.ranks.is_main and ((it + 1) % every == 0 or it + 1 == iterations):
                now = time.perf_counter()
                clock, tick = clock + now - tick, now
                save_checkpoint(path, {"format": STAGE_FORMAT, "stage": stage, "iteration": it + 1,
                                       "model": model.state_dict(), "optimiser": optimiser.state_dict(),
                                       "numpy_rng": rng.bit_generator.state, "torch_rng": generator.get_state(),
                                       "train_seconds": clock,
                                       **({} if average is None else {"ema": average.state_dict()})})
        self.sampler.clutter_strength = 1.0
        if start >= iterations and path.exists():
            load_weights(model, load_checkpoint(path, STAGE_FORMAT, STAGE_KEYS)["model"], path, stage)
        if average is not None:  # the stage's result (and the bundle's weights) is the average
            copy_average_into(model, average)
        selected = None if best is None else best.load_into(model)   # our option: the best validated weights
        if stage == "generative":
            metrics["latent_norm_batches"] = self.calibrate_latent_norm()
        model.eval()
        return {"iterations": iterations, "resumed_from": start, "seconds": time.perf_counter() - t0,
                **({} if selected is None else {"selected_iteration": selected}), **metrics}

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
