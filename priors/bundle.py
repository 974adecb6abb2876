"""The prior bundle, `checkpoints/prior.pt`: its format, what it holds, its save and its load.

A bundle holds plain values only (weights-only checkpoints, src/core/checkpoint.py): the prior kind, the
`prior` and `data` config sections that built the networks, the seed, the state dicts of f_R, f_G and the
optional diffusion denoiser, and the optional latent reference.
"""
from __future__ import annotations

from pathlib import Path

from omegaconf import OmegaConf

from priors.build import build_diffusion, build_orientation, build_shape_prior
from priors.latent_reference import LatentReference
from src.core.bundle_config import bundle_errors, stored_section
from src.core.checkpoint import load_checkpoint, load_weights, save_checkpoint
from src.core.config import group_choices
from src.core.device import CPU, resolve_device
from src.core.errors import GrabsError

PRIOR_FORMAT = "grabs-prior"
PRIOR_KEYS = ("kind", "prior_cfg", "data_cfg", "seed", "orientation", "shape_prior")


def bundle_path(path: str | Path) -> Path:
    """A bundle file, or the run directory holding one -> the bundle file."""
    path = Path(path)
    return path / "checkpoints" / "prior.pt" if path.is_dir() else path


def read_prior_payload(path: str | Path, required=()) -> dict:
    """The bundle's raw payload (state dicts, plain configs), checked for its format and `required` keys."""
    return load_checkpoint(bundle_path(path), PRIOR_FORMAT, tuple(required))


def save_prior_bundle(path: Path, kind: str, prior_cfg, data_cfg, seed: int, orientation, shape_prior,
                      diffusion=None, reference: LatentReference | None = None) -> Path:
    """Write a bundle atomically: the networks' state dicts and the resolved config sections that built them."""
    payload = {"format": PRIOR_FORMAT, "version": 1, "kind": str(kind),
               "prior_cfg": OmegaConf.to_container(prior_cfg, resolve=True),
               "data_cfg": OmegaConf.to_container(data_cfg, resolve=True), "seed": int(seed),
               "orientation": orientation.state_dict(), "shape_prior": shape_prior.state_dict(),
               "diffusion": None if diffusion is None else diffusion.state_dict(),
               "latent_reference": None if reference is None else reference.state_dict()}
    return save_checkpoint(path, payload)


def load_prior_bundle(path: str | Path, device=None) -> dict:
    """Networks (on `device`, default CPU) and configs of a `checkpoints/prior.pt` bundle (or of a
    run directory holding one)."""
    path = bundle_path(path)
    payload = read_prior_payload(path, PRIOR_KEYS)
    if payload["kind"] not in group_choices("prior"):
        raise GrabsError(f"{path}: broken bundle: unknown prior kind {payload['kind']!r}; valid: {', '.join(group_choices('prior'))}")
    prior_cfg = stored_section(path, payload, "prior_cfg", "prior", ("encoder", "decoder", "objectness"), payload["kind"])
    data_cfg = stored_section(path, payload, "data_cfg", "data", ("kind",), choice_key="name")
    with bundle_errors(path):
        seed = int(payload["seed"])
        orientation, shape_prior = build_orientation(prior_cfg), build_shape_prior(prior_cfg)
        load_weights(orientation, payload["orientation"], path, "orientation")
        load_weights(shape_prior, payload["shape_prior"], path, "shape prior")
        diffusion = None
        if payload.get("diffusion") is not None:
            diffusion = build_diffusion(prior_cfg)
            load_weights(diffusion, payload["diffusion"], path, "diffusion")
            diffusion.eval()
        reference = None
        if payload.get("latent_reference") is not None:
            reference = LatentReference.from_state_dict(payload["latent_reference"])
    if reference is None and bool(prior_cfg.objectness.latent_check.enabled):
        raise GrabsError(f"{path}: prior.objectness.latent_check is on but the bundle has no latent reference; "
                         "start its training command again (finished stages are skipped) to write one")
    device = resolve_device(device or CPU)
    return {"path": path, "latent_reference": reference, "prior_cfg": prior_cfg, "data_cfg": data_cfg, "seed": seed,
            "kind": payload["kind"], "orientation": orientation.to(device).eval(), "shape_prior": shape_prior.to(device).eval(),
            "diffusion": None if diffusion is None else diffusion.to(device)}
