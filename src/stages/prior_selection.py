"""Our option `prior.validation.select: best` (`last` = the paper's: a stage ends with its last
weights): a stage ends with the weights of its best validation instead.

Every validation of the stage offers its metrics and the weights it measured (the weight average
where `prior.ema_decay` keeps one); an improvement is written atomically to
`checkpoints/<stage>_best.pt`, which a resumed run reads back, so the choice spans every start.
The generative and diffusion stages are judged by the validation verdict AUC (higher is better),
the orientation stage by f_R's median yaw error up to symmetry (lower is better).
"""
from __future__ import annotations

from pathlib import Path

import torch

from src.core.checkpoint import load_checkpoint, load_weights, save_checkpoint

BEST_FORMAT = "grabs-prior-best-v1"
BEST_KEYS = ("iteration", "value", "model")
METRICS = {"orientation": ("median_of_class_median_yaw_symmetric_deg", -1.0),
           "generative": ("verdict_auc", 1.0), "diffusion": ("verdict_auc", 1.0)}


class BestValidated:
    """The best validated weights of one stage, kept in `ckpt_dir/<stage>_best.pt`."""

    def __init__(self, ckpt_dir: Path, stage: str) -> None:
        self.path, self.stage = Path(ckpt_dir) / f"{stage}_best.pt", stage
        self.metric, self.sign = METRICS[stage]
        self.iteration, self.value = None, None
        if self.path.exists():
            state = load_checkpoint(self.path, BEST_FORMAT, BEST_KEYS)
            self.iteration, self.value = int(state["iteration"]), float(state["value"])

    def offer(self, iteration: int, metrics: dict, model: torch.nn.Module) -> bool:
        """Keep `model`'s current weights if `metrics` beat the best so far; returns whether it did."""
        value = float(metrics[self.metric])
        if value != value or (self.value is not None and self.sign * value <= self.sign * self.value):
            return False                                  # nan, or no better (ties keep the earlier)
        save_checkpoint(self.path, {"format": BEST_FORMAT, "stage": self.stage, "iteration": int(iteration),
                                    "metric": self.metric, "value": value, "model": model.state_dict()})
        self.iteration, self.value = int(iteration), value
        return True

    def load_into(self, model: torch.nn.Module) -> int | None:
        """Load the best weights into `model`; returns their iteration (None: nothing validated yet)."""
        if not self.path.exists():
            return None
        load_weights(model, load_checkpoint(self.path, BEST_FORMAT, BEST_KEYS)["model"], self.path, self.stage)
        return self.iteration
