"""What each prior stage and each training option does, as objects the stage loop calls.

`recipe_for(trainer, stage)` builds a `StageRecipe` once from the config: the stage's sizes,
the batch a step draws, its loss, what validation measures, and its `Schedule`s, which set a
step's sampler, learning rate and loss weights from its iteration. `stage_hooks` builds the
`StageHook`s around the steps: the weight average (`prior.ema_decay`) and validation
(`prior.validation`, with `select=best`). `trainer` is the `PriorTrainer` (src/stages/prior.py).
"""
from __future__ import annotations

import time

import numpy as np
import torch
from torch import nn

from priors.orientation import angles_from_sin_cos, orientation_loss
from priors.rotation import canonicalise, euler_to_matrix, wrap_angle
from priors.shape_prior import kl_divergence, sdf_loss
from priors.symmetry import symmetric_targets
from src.core.errors import GrabsError
from src.core.weight_average import copy_average_into, make_average, weights_of
from src.stages.prior_selection import BestValidated


def warmup_factor(iteration: int, warmup: int) -> float:
    """0 for the first quarter of `warmup` iterations, then linear up to 1 at `warmup`
    (always 1 when `warmup` is 0)."""
    if warmup <= 0:
        return 1.0
    hold = warmup // 4
    return float(min(1.0, max(0.0, (iteration - hold) / max(1, warmup - hold))))


def due(step: int, every: int, last: int) -> bool:
    """Whether something done every `every` steps (and at the last) is done after `step`."""
    return step % every == 0 or step == last


# schedules: a step's settings from its iteration ------------------------------------------------
class Schedule:
    """Set before each step from its iteration; returns the loss weights it sets (none here)."""

    def apply(self, iteration: int, optimiser: torch.optim.Optimizer) -> dict:
        return {}

    def logged(self, optimiser: torch.optim.Optimizer) -> dict:
        """Columns it adds to the stage's log rows."""
        return {}

    def end(self) -> None:
        """Undo its settings when the stage ends."""


class ClutterRamp(Schedule):
    """`prior.clutter_warmup` (0 = the paper): the sampler's clutter probabilities ramp in."""

    def __init__(self, sampler, warmup: int):
        self.sampler, self.warmup = sampler, warmup

    def apply(self, iteration, optimiser):
        self.sampler.clutter_strength = warmup_factor(iteration, self.warmup)
        return {}

    def end(self):
        self.sampler.clutter_strength = 1.0


class KlRamp(Schedule):
    """`prior.kl_warmup` (0 = the paper: constant): the KL weight's factor `kl` ramps in."""

    def __init__(self, warmup: int):
        self.warmup = warmup

    def apply(self, iteration, optimiser):
        return {"kl": warmup_factor(iteration, self.warmup)}


class LrSteps(Schedule):
    """`prior.lr_milestones`: the lr times `decay` per milestone passed, set from the iteration
    (so a resumed run follows the same schedule), and logged."""

    def __init__(self, lr: float, milestones: list[int], decay: float):
        self.initial, self.milestones, self.decay = lr, milestones, decay

    def apply(self, iteration, optimiser):
        for group in optimiser.param_groups:
            group["lr"] = self.initial * self.decay ** sum(iteration >= m for m in self.milestones)
        return {}

    def logged(self, optimiser):
        return {"lr": optimiser.param_groups[0]["lr"]}


# recipes: what differs between the stages -------------------------------------------------------
class StageRecipe:
    """One stage: sizes, batches, loss, validation measure and schedules."""

    stage = ""
    with_sdf = False                  # whether its batches carry SDF queries

    def __init__(self, trainer, iterations: int, lr: float, batch_size: int, schedules: list[Schedule]):
        self.trainer = trainer
        self.iterations, self.learning_rate, self.batch_size, self.schedules = iterations, lr, batch_size, schedules
        self.model = trainer.model_of(self.stage)

    def prepare(self, iteration: int, optimiser: torch.optim.Optimizer) -> dict:
        """Apply the schedules for step `iteration`; returns the loss weights they set."""
        weights: dict = {}
        for schedule in self.schedules:
            weights.update(schedule.apply(iteration, optimiser))
        return weights

    def draw(self, rng: np.random.Generator, generator: torch.Generator) -> dict:
        return self.trainer.sampler.batch(self.batch_size, rng, generator, with_sdf=self.with_sdf)

    def logged(self, optimiser: torch.optim.Optimizer) -> dict:
        return {k: v for s in self.schedules for k, v in s.logged(optimiser).items()}

    def loss(self, batch: dict, generator: torch.Generator, **weights) -> tuple[torch.Tensor, dict]:
        raise NotImplementedError

    def measure(self, validation, iteration: int) -> dict:
        """The validation metrics of the networks as they are at `iteration`: f_R's and f_G's verdict."""
        return validation.measure(self.trainer.orientation, self.trainer.shape_prior)

    def end(self) -> dict:
        """After the stage's final weights are in place; returns summary entries."""
        for schedule in self.schedules:
            schedule.end()
        return {}

    def canonical(self, observed: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """(f_R's angles, the f_R-canonicalised inputs) of a batch, without gradients."""
        with torch.no_grad():
            angles = self.trainer.orientation(observed)
            return angles, canonicalise(observed, angles)


class OrientationRecipe(StageRecipe):
    """f_R on the observed clouds."""

    stage = "orientation"

    def __init__(self, trainer):
        o = trainer.cfg.prior.orientation
        super().__init__(trainer, int(o.iterations), float(o.lr), int(o.batch_size), [])
        self.points_loss, self.l1_weight = bool(o.canonical_points_loss), float(o.l1_weight)

    def loss(self, batch, generator, **weights):
        sc = self.trainer.orientation.sin_cos(batch["observed"])
        pred = angles_from_sin_cos(sc)
        turns = batch.get("yaw_turns")  # our option prior.orientation.symmetric_loss (None: the paper's loss)
        loss = orientation_loss(sc, batch["angles"], batch["observed"] if self.points_loss else None, self.l1_weight, turns)
        error = wrap_angle(pred[:, 0] - batch["angles"][:, 0]).abs().rad2deg()
        logged = {"loss": loss.item(), "median_yaw_error_deg": error.median().item()}
        if turns is not None:  # up to each object's own turns, as the evaluation measures it
            turn_error = wrap_angle(pred[:, :1] - symmetric_targets(batch["angles"])[..., 0]).abs().rad2deg()
            logged["median_yaw_error_symmetric_deg"] = turn_error.masked_fill(~turns, 360.0).min(1).values.median().item()
        return loss, logged

    def measure(self, validation, iteration):
        return validation.measure_orientation(self.trainer.orientation)  # f_G is not trained yet: f_R's yaw error alone


def _to_frame_of(queries: torch.Tensor, true_angles: torch.Tensor, pred_angles: torch.Tensor) -> torch.Tensor:
    """Queries (B, Q, 3) of the true canonical frame, expressed in the f_R-canonicalised frame."""
    r_true, r_pred = euler_to_matrix(true_angles), euler_to_matrix(pred_angles)
    return queries @ (r_pred.transpose(-1, -2) @ r_true).transpose(-1, -2)


class GenerativeRecipe(StageRecipe):
    """f_G on f_R-canonicalised inputs: SDF loss plus the weighted KL, with our schedules."""

    stage, with_sdf = "generative", True

    def __init__(self, trainer):
        p = trainer.cfg.prior
        lr, milestones = float(p.lr), [int(m) for m in p.lr_milestones]
        schedules = [ClutterRamp(trainer.sampler, int(p.clutter_warmup)), KlRamp(int(p.kl_warmup))]
        super().__init__(trainer, int(p.iterations), lr, int(p.batch_size),
                         schedules + ([LrSteps(lr, milestones, float(p.lr_decay))] if milestones else []))
        s = p.sdf_loss
        self.sdf_args = (float(s.far_error), float(s.far_weight), bool(s.balance_sign))
        self.kl_weight = float(p.kl_weight)

    def loss(self, batch, generator, kl: float = 1.0):
        t = self.trainer
        pred_angles, inputs = self.canonical(batch["observed"])
        mu, logvar = t.shape_prior.encode(inputs)
        if logvar is None:
            z = mu
        else:  # the whole batch's noise, this rank's rows (all of it in one process)
            r = t.ranks
            noise = torch.randn((len(mu) * r.world, mu.shape[1]), generator=generator)[r.rank::r.world]
            z = mu + noise.to(mu.device) * (0.5 * logvar).exp()
        queries = _to_frame_of(batch["queries"], batch["angles"], pred_angles)
        l_sdf = sdf_loss(t.shape_prior.sdf(z, queries), batch["sdf"], *self.sdf_args)
        kl_term = kl_divergence(mu, logvar)
        loss = l_sdf + kl * self.kl_weight * kl_term
        return loss, {"loss": loss.item(), "sdf_l1": l_sdf.item(), "kl": kl_term.item()}

    def measure(self, validation, iteration):
        """The latent BatchNorm re-measured first (full clutter), from a stream seeded by the iteration."""
        sampler = self.trainer.sampler
        strength, sampler.clutter_strength = sampler.clutter_strength, 1.0
        self.trainer.calibrate_latent_norm(iteration)
        sampler.clutter_strength = strength
        return super().measure(validation, iteration)

    def end(self):
        super().end()
        return {"latent_norm_batches": self.trainer.calibrate_latent_norm()}


class DiffusionRecipe(StageRecipe):
    """The latent denoiser on the frozen f_R and f_G's latents."""

    stage = "diffusion"

    def __init__(self, trainer):
        if trainer.diffusion is None:
            raise GrabsError("the diffusion stage needs prior=diffusion")
        p = trainer.cfg.prior
        super().__init__(trainer, int(p.diffusion.iterations), float(p.diffusion.lr), int(p.batch_size), [])

    def loss(self, batch, generator, **weights):
        _, inputs = self.canonical(batch["observed"])
        with torch.no_grad():
            z0 = self.trainer.shape_prior.latent(inputs)
        loss = self.trainer.diffusion.loss(z0, inputs, generator)
        return loss, {"loss": loss.item()}

    def measure(self, validation, iteration):
        t = self.trainer
        return validation.measure(t.orientation, t.shape_prior, t.diffusion)


RECIPES = {r.stage: r for r in (OrientationRecipe, GenerativeRecipe, DiffusionRecipe)}


def recipe_for(trainer, stage: str) -> StageRecipe:
    return RECIPES[stage](trainer)


class StageLoss(nn.Module):
    """A recipe's loss as a module over the trained network, so that DDP can wrap it."""

    def __init__(self, recipe: StageRecipe):
        super().__init__()
        self.model, self._loss = recipe.model, recipe.loss

    def forward(self, batch: dict, generator: torch.Generator, weights: dict):
        return self._loss(batch, generator, **weights)


# hooks: what a stage does around its steps ------------------------------------------------------
class TrainClock:
    """Training wall seconds of a stage over every start, validation time left out."""

    def __init__(self, seconds: float):
        self.seconds, self.tick = seconds, time.perf_counter()

    def lap(self) -> float:
        """Add the time since the last tick; returns the total."""
        now = time.perf_counter()
        self.seconds, self.tick = self.seconds + now - self.tick, now
        return self.seconds

    def restart(self) -> None:
        """Time from now on counts (what came since the last tick does not)."""
        self.tick = time.perf_counter()


class StageHook:
    """Something a stage does around its steps; each method is a no-op here."""

    def begin(self, start: int) -> None:
        """Before the first step of this start (`start`: the iteration resumed from)."""

    def after_step(self, step: int) -> None:
        """After step `step` (counted from 1) is trained and logged."""

    def state(self) -> dict:
        """What it adds to the stage checkpoint."""
        return {}

    def end(self) -> dict:
        """After the last step; returns summary entries."""
        return {}


class WeightAverage(StageHook):
    """`prior.ema_decay` (0 = the paper): an EMA of the weights, which validation and the stage's
    result use; a checkpoint written without one starts it from the weights it resumes with."""

    def __init__(self, model: nn.Module, average, state: dict):
        self.model, self.average = model, average
        if "ema" in state:
            average.load_state_dict(state["ema"])

    def after_step(self, step):
        self.average.update_parameters(self.model)

    def state(self):
        return {"ema": self.average.state_dict()}

    def end(self):
        copy_average_into(self.model, self.average)
        return {}


class Validation(StageHook):
    """`prior.validation.every`: the trainer's `validate` at step 0 and every `every` steps (on the
    averaged weights, if any); with `best`, each measure is offered to it and the stage ends with
    the best weights."""

    def __init__(self, trainer, recipe: StageRecipe, every: int, average, best: BestValidated | None, clock: TrainClock):
        self.trainer, self.recipe, self.every = trainer, recipe, every
        self.average, self.best, self.clock = average, best, clock

    def begin(self, start):
        if start == 0:  # where the curve starts
            self.trainer.validate(self.recipe.stage, 0, 0.0)
            self.recipe.model.train()

    def after_step(self, step):
        if not due(step, self.every, self.recipe.iterations):
            return
        model, seconds = self.recipe.model, self.clock.lap()
        with weights_of(model, self.average):
            measured = self.trainer.validate(self.recipe.stage, step, seconds)
            if self.best is not None:
                self.best.offer(step, measured, model)
        model.train()
        self.clock.restart()  # validation time is not training time

    def end(self):
        selected = None if self.best is None else self.best.load_into(self.recipe.model)
        return {} if selected is None else {"selected_iteration": selected}


def stage_hooks(trainer, recipe: StageRecipe, state: dict, clock: TrainClock) -> list[StageHook]:
    """The hooks of `prior.ema_decay` and `prior.validation` (validation on rank 0 only), in the
    order they run; `state`: the stage checkpoint resumed from (empty for a new stage)."""
    p, main = trainer.cfg.prior, trainer.ranks.is_main
    select = str(p.validation.select)
    if select not in ("last", "best"):
        raise GrabsError(f"prior.validation.select must be last or best, got {select}")
    if select == "best" and not int(p.validation.every):
        raise GrabsError("prior.validation.select=best needs validation: set prior.validation.every > 0")
    average = make_average(recipe.model, float(p.ema_decay))
    hooks: list[StageHook] = [] if average is None else [WeightAverage(recipe.model, average, state)]
    if int(p.validation.every) and main:
        best = BestValidated(trainer.ckpt_dir, recipe.stage) if select == "best" else None
        hooks.append(Validation(trainer, recipe, int(p.validation.every), average, best, clock))
    return hooks
