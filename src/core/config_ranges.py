"""The valid range of every size, count, rate and probability in the config: one rule per kind.

`check_ranges(cfg)` runs where the config is read (`load_config`), so a bad value is one line
naming the key, the value and the valid range, before any work starts:

    error: seg.batch_size=0 is out of range: expects an integer >= 1

A key is listed under exactly one kind (shell-style patterns: `*.lr` is every learning rate), and
every numeric key of every config has one (tests/test_bad_values.py). `null` is valid only where
the key's kind says "or null" (an option that null turns off). A list of numbers is checked as a
whole: each entry of a list of widths (`list_of`), or a `[low, high]` pair (`pair_of`).
The same kinds check command-line flags (`Range.parse`, e.g. `--limit`, `--nms-iou`).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, replace
from fnmatch import fnmatchcase
from functools import lru_cache
from typing import Any, Callable, Iterable

from src.core.errors import GrabsError


def _integer(v: Any) -> bool:
    return isinstance(v, int) and not isinstance(v, bool)


def _number(v: Any) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)


@dataclass(frozen=True)
class Range:
    """A kind of value: the test it must pass and that test in words."""
    words: str
    accepts: Callable[[Any], bool]
    integer: bool = False
    nullable: bool = False

    def or_null(self) -> "Range":
        return replace(self, words=f"{self.words}, or null", nullable=True)

    def valid(self, value: Any) -> bool:
        return self.nullable if value is None else bool(self.accepts(value))

    def check(self, key: str, value: Any) -> Any:
        """`value`, or a GrabsError naming `key`, the value and the range."""
        if not self.valid(value):
            raise GrabsError(f"{key}={'null' if value is None else repr(value)} is out of range: expects {self.words}")
        return value

    def parse(self, flag: str, text: str | None) -> Any:
        """A command-line flag's text -> its value in this range (None stays None: the flag was not given)."""
        if text is None:
            return None
        if self.nullable and str(text).lower() in ("null", "none"):
            return None
        try:
            value = int(text) if self.integer else float(text)
        except ValueError:
            raise GrabsError(f"{flag} {text!r} is not a number: expects {self.words}") from None
        return self.check(flag, value)


COUNT = Range("an integer >= 1", lambda v: _integer(v) and v >= 1, integer=True)
NON_NEGATIVE_COUNT = Range("an integer >= 0", lambda v: _integer(v) and v >= 0, integer=True)
POSITIVE = Range("a finite number > 0", lambda v: _number(v) and v > 0)
NON_NEGATIVE = Range("a finite number >= 0", lambda v: _number(v) and v >= 0)
PROBABILITY = Range("a number in [0, 1]", lambda v: _number(v) and 0 <= v <= 1)
OPEN_UNIT = Range("a number in (0, 1)", lambda v: _number(v) and 0 < v < 1)
ABOVE_ONE = Range("a finite number > 1", lambda v: _number(v) and v > 1)          # gaps in median point spacings
PORT = Range("an integer in [1, 65535]", lambda v: _integer(v) and 1 <= v <= 65535, integer=True)
FINITE = Range("a finite number", _number)                                        # rewards, log-variances
DECAY = Range("a number in [0, 1)", lambda v: _number(v) and 0 <= v < 1)
AT_LEAST_ONE = Range("a finite number >= 1", lambda v: _number(v) and v >= 1)     # oversampling factors
GRID = Range("an integer >= 2", lambda v: _integer(v) and v >= 2, integer=True)   # marching-cubes nodes per axis
EVEN = Range("an even integer >= 2", lambda v: _integer(v) and v >= 2 and v % 2 == 0, integer=True)
ANGLE_OF_VIEW = Range("a number in (0, 180)", lambda v: _number(v) and 0 < v < 180)
INPUT_SCALE = Range('a finite number > 0, "extent", or null', lambda v: v == "extent" or POSITIVE.valid(v), nullable=True)
OBJECT_SIZE = Range('a finite number > 0, or "metric"', lambda v: v == "metric" or POSITIVE.valid(v))


def power_of_two(least: int) -> Range:
    """Grid sizes halved down to 4 nodes per axis: 4 * 2^k, at least `least`."""
    return Range(f"a power of two >= {least}", lambda v: _integer(v) and v >= least and v & (v - 1) == 0, integer=True)


LOGGERS = ("csv", "wandb", "tensorboard")       # `logger`: src/core/run_logger.py
WANDB_MODES = ("offline", "online")              # `run.wandb`


def one_of(*names: str) -> Range:
    """A name from a fixed set."""
    return Range(f"one of {', '.join(names)}", lambda v: v in names)


def list_of(kind: Range, words: str, empty: bool = False) -> Range:
    """A list whose every entry is of `kind` (`words`: the list in words); empty only if `empty`."""
    return Range(f"a list of {words}", lambda v: isinstance(v, list) and (empty or len(v) > 0)
                 and all(kind.valid(x) for x in v))


def pair_of(kind: Range) -> Range:
    """`[low, high]` with both of `kind` and low <= high: the interval a value is drawn from."""
    return Range(f"[low, high] with low <= high, each {kind.words}",
                 lambda v: isinstance(v, list) and len(v) == 2 and all(kind.valid(x) for x in v) and v[0] <= v[1])


COUNTS = list_of(COUNT, "integers >= 1")

# kind -> the keys (patterns) it governs
RANGES: dict[Range, tuple[str, ...]] = {
    COUNT: (
        "*.batch_size", "*.epochs", "*.iterations", "*.checkpoint_every", "prior.log_every",
        "rl.n_agents", "rl.max_steps", "rl.ppo.minibatch_size", "rl.collector.workers", "rl.masks.min_hits",
        "rl.buffer.capacity", "rl.buffer.max_scene_points", "rl.container.structure.max_planes",
        "rl.collector.slurm.timeout_min", "rl.collector.slurm.slurm_cpus_per_task",
        "seg.network_seeds", "seg.backbone.out_dim", "seg.backbone.blocks_per_level", "seg.head.hidden_dim",
        "seg.head.n_heads", "seg.head.ffn_dim", "seg.head.n_layers",
        "policy.n_points", "policy.feature_dim", "policy.n_queries", "policy.n_heads", "policy.n_layers",
        "policy.ffn_dim", "policy.trunk_hidden",
        "prior.latent_dim", "prior.encoder.n_points", "prior.encoder.attention_heads", "prior.encoder.out_dim",
        "prior.encoder.voxel.width", "prior.orientation.hidden", "prior.decoder.width", "prior.decoder.n_blocks",
        "prior.decoder.grid.channels", "prior.sdf_loss.n_queries", "prior.diffusion.timesteps",
        "prior.diffusion.ddim_steps", "prior.diffusion.denoiser_width", "prior.diffusion.denoiser_layers",
        "prior.latent_norm_batches", "prior.mesh.n_surface_samples", "prior.objectness.latent_check.k",
        "prior.*.objects_per_class", "prior.*.non_objects_per_kind",
        "data.objects.per_class.*", "data.objects.n_surface", "data.objects.n_near", "data.objects.n_uniform",
        "data.objects.partial.n_points", "data.objects.partial.min_views", "data.objects.partial.max_views",
        "data.objects.partial.image_size", "data.objects.clutter.max_holes",
        "data.rooms.n_points", "data.rooms.min_objects", "data.rooms.max_objects", "data.rooms.max_attempts",
        "data.segmentation.n_queries",
        "baselines.hdbscan.min_cluster_size", "baselines.hdbscan.min_samples", "baselines.efem.n_seeds",
        "baselines.random_containers.per_scene"),
    COUNT.or_null(): ("seg.head.n_queries", "seg.head.max_attention_points", "seg.loss.match_points",
                      "data.rooms.scan_views"),
    NON_NEGATIVE_COUNT: (
        "seed", "prior.validation.every", "prior.clutter_warmup", "prior.kl_warmup", "rl.ppo.drop_failed_min",
        "rl.container.min_points", "seg.evaluation.min_points", "data.segmentation.min_points",
        "prior.objectness.min_candidate_points", "prior.service.cache_entries", "prior.decoder.fourier_frequencies",
        "rl.collector.slurm.slurm_gpus_per_node", "data.scenes.*"),
    NON_NEGATIVE_COUNT.or_null(): ("seg.seed", "seg.inference.min_points", "data.segmentation.chair_class_id"),
    COUNTS: ("seg.backbone.widths", "policy.point_mlp", "prior.encoder.sa_npoints", "prior.encoder.sa_nsample",
             "prior.encoder.sa_widths", "data.areas"),
    list_of(NON_NEGATIVE_COUNT, "integers >= 0", empty=True): ("prior.lr_milestones",),
    list_of(NON_NEGATIVE_COUNT, "integers >= 0").or_null(): ("data.segmentation.eval_class_ids",),
    list_of(POSITIVE, "finite numbers > 0"): ("prior.encoder.sa_radii",),
    GRID: ("prior.mesh.grid_resolution", "data.objects.mesh_resolution"),
    power_of_two(4): ("prior.decoder.grid.resolution",),
    power_of_two(8): ("prior.encoder.voxel.resolution",),
    EVEN: ("prior.diffusion.time_embedding_dim",),
    POSITIVE: (
        "*.lr", "*.grad_clip", "seg.backbone.voxel_size", "rl.block_radius", "rl.container.init_radius",
        "rl.container.min_radius", "rl.container.max_radius", "rl.move_step", "rl.ppo.clip",
        "data.chamfer_threshold", "prior.objectness.sdf_threshold", "prior.lr_decay", "prior.decoder.latent_scale",
        "prior.*.extent", "prior.mesh.grid_extent", "prior.negatives.empty_sdf", "*.wall_height",
        "data.objects.near_band", "data.objects.uniform_extent",
        "data.object_size_bounds.max_*", "baselines.efem.init_radius", "baselines.efem.margin"),
    POSITIVE.or_null(): ("rl.container.max_height", "data.container_max_height", "rl.reward.side.margin"),
    pair_of(POSITIVE): (
        "seg.augment.scale", "data.objects.clutter.hole_radius", "data.objects.partial.distance", "data.rooms.aspect",
        "data.rooms.ground_long_side", "prior.negatives.size", "prior.negatives.mixture.scale",
        "prior.negatives.on_floor.radius"),
    AT_LEAST_ONE: ("data.rooms.oversample",),
    ABOVE_ONE: ("rl.reward.split.gap",),
    ABOVE_ONE.or_null(): ("seg.inference.piece_gap",),
    NON_NEGATIVE: (
        "*.weight_decay", "seg.loss.*_weight", "rl.ppo.entropy_coef", "rl.ppo.critic_coef", "prior.kl_weight",
        "prior.service.lipschitz", "prior.orientation.l1_weight", "prior.orientation.max_tilt_deg",
        "prior.sdf_loss.far_*", "rl.container.structure.min_extent", "seg.augment.xy_shift",
        "data.objects.clutter.noise_std", "data.objects.clutter.max_fragment_ratio", "data.object_size_bounds.min_spread"),
    NON_NEGATIVE.or_null(): (
        "rl.reward.cap_margin", "rl.reward.min_height", "rl.container.floor_margin", "rl.container.structure.distance"),
    FINITE: ("rl.reward.positive", "rl.reward.negative"),
    FINITE.or_null(): ("prior.logvar_init",),
    DECAY: ("prior.ema_decay",),
    PROBABILITY: (
        "seg.head.dropout", "rl.ppo.gamma", "rl.ppo.gae_lambda", "rl.ppo.drop_failed_fraction", "rl.masks.merge_iou", "rl.masks.containment",
        "rl.container.structure.min_fraction", "baselines.hdbscan.max_fraction", "prior.objectness.latent_check.quantile",
        "prior.oracle.coverage", "prior.oracle.purity", "prior.sdf_loss.near_fraction", "prior.negatives.p",
        "prior.negatives.*.p", "prior.negatives.*.p_*", "prior.negatives.mixture.max_share", "data.objects.clutter.p_*"),
    pair_of(PROBABILITY): (
        "data.objects.clutter.cut_keep", "prior.negatives.partial.keep", "prior.negatives.on_floor.keep",
        "prior.negatives.on_floor.floor_share"),
    PROBABILITY.or_null(): ("seg.inference.nms_iou", "rl.reward.split.share", "data.rooms.contact"),
    OPEN_UNIT: ("seg.inference.mask_threshold", "rl.resize_ratio", "rl.reward.side.share", "prior.diffusion.beta_*"),
    ANGLE_OF_VIEW: ("data.objects.partial.fov_deg",),
    PORT: ("rl.collector.tcp_port", "rl.collector.priors_port"),
    INPUT_SCALE: ("prior.objectness.input_scale",),
    OBJECT_SIZE: ("data.rooms.object_size",),
    one_of(*LOGGERS): ("logger",),
    one_of(*WANDB_MODES): ("run.wandb",),
}


# pairs of keys whose values must come in order (low <= high) where both are set
ORDERED: tuple[tuple[str, str], ...] = (
    ("data.rooms.min_objects", "data.rooms.max_objects"),
    ("data.objects.partial.min_views", "data.objects.partial.max_views"),
    ("rl.container.min_radius", "rl.container.max_radius"),
    ("rl.container.min_radius", "rl.container.init_radius"),
    ("rl.container.init_radius", "rl.container.max_radius"),
    ("prior.diffusion.beta_start", "prior.diffusion.beta_end"),
    ("data.object_size_bounds.min_spread", "data.object_size_bounds.max_spread"),
)


@lru_cache(maxsize=None)             # the same keys come back with every config read
def range_of(key: str) -> Range | None:
    """The kind governing the dotted `key`, or None for a key no rule covers."""
    return next((kind for kind, patterns in RANGES.items() if any(fnmatchcase(key, p) for p in patterns)), None)


def check_ranges(values: Iterable[tuple[str, Any]]) -> None:
    """(dotted key, value) pairs of a resolved config: a GrabsError for the first value out of its range."""
    seen = {}
    for key, value in values:
        kind = range_of(key)
        if kind is not None:
            kind.check(key, value)
        seen[key] = value
    for low, high in ORDERED:
        if seen.get(low) is not None and seen.get(high) is not None and seen[low] > seen[high]:
            raise GrabsError(f"{low}={seen[low]} exceeds {high}={seen[high]}: expects {low} <= {high}")
