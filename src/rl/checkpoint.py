"""The discovery run's checkpoint, `checkpoints/rl_last.pt`: its format, its save and load, and the agent
read from it without a trainer.

It holds plain values only (weights-only checkpoints, src/core/checkpoint.py): the iteration, the env's
visit state, numpy and torch RNG states, the resolved run config, the buffer's mask count, the state
dicts of the actor (its scene backbone included), the critic and the optimisers (when the policy trains)
and, in the joint form, the segmentation model's.
"""
from __future__ import annotations

from pathlib import Path

from policies.build import build_actor_critic
from policies.scene_encoder import SceneEncoder
from segmentation.build import build_backbone
from src.core.checkpoint import load_checkpoint, load_weights
from src.core.device import resolve_device, to_device
from src.core.errors import GrabsError
from src.core.train_state import resume_train_state, save_train_state

RL_FORMAT = "grabs-rl-checkpoint-v1"
RL_KEYS = ("iteration", "env", "rng", "torch_rng", "buffer_total")


def rl_checkpoint_path(run_dir: str | Path) -> Path:
    return Path(run_dir) / "checkpoints" / "rl_last.pt"


def save_rl_state(path: Path, parts: dict, **extra) -> Path:
    """Write a trainer's `parts` (networks, optimisers, scalers, generators) and plain `extra` values
    atomically (src/core/train_state.py)."""
    return save_train_state(path, RL_FORMAT, parts, **extra)


def resume_rl_state(path: Path, parts: dict) -> dict | None:
    """Read a trainer's checkpoint back into its `parts`; its plain values, or None when there is none."""
    return resume_train_state(path, RL_FORMAT, parts, RL_KEYS)


def read_rl_state(path: Path) -> dict:
    """The checkpoint's payload, checked for its format and the trainer's keys."""
    return load_checkpoint(path, RL_FORMAT, RL_KEYS)


def load_actor(cfg, run_dir: str | Path | None):
    """The trained agent of a `train rl` run -> (actor, its scene encoder) on `cfg.device`, in eval mode.

    Built from `cfg.policy` and `cfg.seg.backbone` and loaded from the run's `rl_last.pt`; the run's buffer
    and env are never opened. Show the encoder each scene (`encoder.set_scene(points)`) before acting."""
    if run_dir is None or not rl_checkpoint_path(run_dir).is_file():
        raise GrabsError(f"the trained agent needs a `train rl` run directory with checkpoints/rl_last.pt, got {run_dir}")
    path = rl_checkpoint_path(run_dir)
    state = read_rl_state(path)
    if "actor" not in state:
        raise GrabsError(f"{path}: no actor weights (was it written with another policy kind?)")
    device = resolve_device(cfg.device)
    encoder = SceneEncoder(to_device(build_backbone(cfg.seg.backbone), device), share_grad_pass=True)
    actor, _ = build_actor_critic(cfg.policy, encoder)
    actor = to_device(actor, device)
    load_weights(actor, state["actor"], path, "actor")
    return actor.eval(), encoder

