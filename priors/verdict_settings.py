"""The settings of the prior's verdict, every check included, read from config in one place
(`VerdictSettings.from_config`; a prior bundle's own: `VerdictSettings.from_bundle`).

Every verdict — the RL reward's priors service, the prior's evaluation and its validation curves,
the latent reference's fitting — is built from one `VerdictSettings`, so they cannot drift apart.
The reward's checks (`REWARD_CHECKS`) judge a candidate inside a container of a scene: they are read
from the `rl` section, and are off for a single object judged alone (the prior's evaluation,
validation and latent reference: no container, floor or superpoints). Adding a check: a field here
(with its config key), its reading in `_reward_checks`, its YAML key and range rule
(src/core/config_ranges.py), and the check itself in `priors/service.py`.
"""
from __future__ import annotations

from dataclasses import dataclass, field, fields, replace

from src.core.config import container_max_height
from src.core.errors import GrabsError


def _key(key: str):
    """A setting of the prior's own verdict, read from config `key` (named in messages)."""
    return field(metadata={"key": key, "check": False, "switch": False})


def _check(key: str, off=None, switch: bool = False):
    """A reward check's setting, read from config `key`, `off` outside the reward; `switch`: the key
    turns one of our checks on (null = off, the paper), so the paper-reward row sets it to null."""
    return field(metadata={"key": key, "check": True, "off": off, "switch": switch})


@dataclass(frozen=True)
class VerdictSettings:
    # the prior's own verdict (reward steps 1-4)
    sdf_threshold: float = _key("prior.objectness.sdf_threshold")         # δ_d: candidate points have |sdf| below it
    chamfer_threshold: float = _key("data.chamfer_threshold")             # δ_c: a reconstruction this close is positive
    reweight_rounds: bool = _key("prior.objectness.reweight_rounds")      # the authors' two SDF re-weighting rounds
    min_candidate_points: int = _key("prior.objectness.min_candidate_points")  # fewer candidate (or container) points: negative
    grid_resolution: int = _key("prior.mesh.grid_resolution")             # marching-cubes grid nodes per axis ...
    grid_extent: float = _key("prior.mesh.grid_extent")                   # ... on [-extent, extent]^3 around the candidate
    n_surface_samples: int = _key("prior.mesh.n_surface_samples")         # dense surface samples for the Chamfer
    ddim_steps: int = _key("prior.diffusion.ddim_steps")                  # diffusion prior only: DDIM steps of the latent
    # our option (1.0 = paper): the centred points times this factor are the networks' input (scene metres
    # -> the prior's units), or "extent": each set scaled so its largest bounding-box side is 1
    input_scale: float | str = _key("prior.objectness.input_scale")
    # the reward's checks on a candidate in a container (REWARD_CHECKS; False / None = off)
    superpoint_vote: bool = _check("rl.reward.superpoint_vote", off=False)   # a superpoint joins when most of its points are in
    # (min_spread, max_spread, max_height) m: the horizontal spread and height a candidate may have
    size_bounds: tuple[float, float, float] | None = _check("data.object_size_bounds")
    # our option, with z the height above the floor: a candidate reaching this (the container's cap minus
    # rl.reward.cap_margin) is cut by the container
    cut_height: float | None = _check("rl.reward.cap_margin", switch=True)
    min_height: float | None = _check("rl.reward.min_height", switch=True)      # our option: less tall is flat
    # our option: a candidate whose second-largest piece (gaps of `split_gap` median spacings,
    # src/geometry/pieces.py) holds >= `split_share` of its points is several objects
    split_share: float | None = _check("rl.reward.split.share", switch=True)
    split_gap: float | None = _check("rl.reward.split.gap")
    # our option: a candidate with >= `side_share` of its points within `side_margin` (m) of the container's
    # side (priors/side_cut.py) is cut by it; needs the containers' states
    side_margin: float | None = _check("rl.reward.side.margin", switch=True)
    side_share: float | None = _check("rl.reward.side.share")

    @classmethod
    def from_config(cls, prior_cfg, data_cfg, rl_cfg=None) -> "VerdictSettings":
        """From the `prior` and `data` config sections and, for the reward, `rl` (its `reward` checks
        and the container's height cap); without `rl` the reward's checks are off."""
        o, m = prior_cfg.objectness, prior_cfg.mesh
        return cls(float(o.sdf_threshold), float(data_cfg.chamfer_threshold), bool(o.reweight_rounds),
                   int(o.min_candidate_points), int(m.grid_resolution), float(m.grid_extent),
                   int(m.n_surface_samples), int(prior_cfg.diffusion.ddim_steps), input_scale(o.input_scale),
                   **(CHECKS_OFF if rl_cfg is None else _reward_checks(rl_cfg, data_cfg)))

    @classmethod
    def from_bundle(cls, bundle: dict) -> "VerdictSettings":
        """The settings a prior bundle was trained and evaluated with (its own config; no reward checks)."""
        return cls.from_config(bundle["prior_cfg"], bundle["data_cfg"])

    def without_reward_checks(self) -> "VerdictSettings":
        """The prior's own verdict: these settings with every reward check off."""
        return replace(self, **CHECKS_OFF)

    def differences(self, other: "VerdictSettings") -> list[str]:
        """`key: other -> self` for each setting that differs (config keys as a user writes them)."""
        return [f"{f.metadata['key']}: {getattr(other, f.name)} -> {getattr(self, f.name)}"
                for f in fields(self) if getattr(self, f.name) != getattr(other, f.name)]


REWARD_CHECKS = tuple(f.name for f in fields(VerdictSettings) if f.metadata["check"])
CHECKS_OFF = {f.name: f.metadata["off"] for f in fields(VerdictSettings) if f.metadata["check"]}
# {config key: the paper's value} of our reward checks' switches, for the paper-reward row (src/stages/pipeline.py)
OUR_REWARD_CHECKS = {f.metadata["key"]: None for f in fields(VerdictSettings) if f.metadata["switch"]}


def input_scale(value) -> float | str:
    """`prior.objectness.input_scale`: null (1.0), a positive number or "extent"; else a one-line error."""
    if value is None:
        return 1.0
    if isinstance(value, str) and value == "extent":
        return value
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not value > 0:
        raise GrabsError(f"prior.objectness.input_scale is {value!r}: expected a positive number or \"extent\"")
    return float(value)


def _optional(value) -> float | None:
    return None if value is None else float(value)


def _reward_checks(rl_cfg, data_cfg) -> dict:
    """`rl.reward`'s checks (with `data.object_size_bounds` and the container's cap) -> the settings' fields."""
    r = rl_cfg.reward
    bounds = data_cfg.object_size_bounds if bool(r.size_checks) else None   # null or off: no size checks
    cap = container_max_height(rl_cfg, data_cfg)
    if r.cap_margin is not None and cap is None:
        raise GrabsError("rl.reward.cap_margin needs a container height cap (rl.container.max_height or "
                         "data.container_max_height), and both are null")
    split = side = (None, None)
    if r.split.share is not None:
        split = float(r.split.share), float(r.split.gap)
        if not (0.0 < split[0] <= 0.5 and split[1] > 1.0):
            raise GrabsError(f"rl.reward.split needs share in (0, 0.5] and gap > 1 (median spacings), got {split[0]}, {split[1]}")
    if r.side.margin is not None:
        side = float(r.side.margin), float(r.side.share)
        if not (side[0] > 0.0 and 0.0 < side[1] < 1.0):
            raise GrabsError(f"rl.reward.side needs margin > 0 (m) and share in (0, 1), got {side[0]}, {side[1]}")
    return {"superpoint_vote": bool(r.superpoint_vote),
            "size_bounds": None if bounds is None else (float(bounds.min_spread), float(bounds.max_spread),
                                                        float(bounds.max_height)),
            "cut_height": None if r.cap_margin is None else float(cap) - float(r.cap_margin),
            "min_height": _optional(r.min_height), "split_share": split[0], "split_gap": split[1],
            "side_margin": side[0], "side_share": side[1]}
