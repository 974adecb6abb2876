"""The settings of the prior's verdict (reward steps 1-4), read from config in one place
(`priors/build.py`: `build_verdict_settings`, `bundle_verdict_settings`).

Every verdict — the RL reward's priors service, the prior's evaluation and its validation curves,
the latent reference's fitting — is built from one `VerdictSettings`, so they cannot drift apart.
"""
from __future__ import annotations

from dataclasses import asdict, dataclass, fields

# where each setting lives in the config (for messages)
CONFIG_KEYS = {
    "sdf_threshold": "prior.objectness.sdf_threshold",
    "chamfer_threshold": "data.chamfer_threshold",
    "reweight_rounds": "prior.objectness.reweight_rounds",
    "min_candidate_points": "prior.objectness.min_candidate_points",
    "grid_resolution": "prior.mesh.grid_resolution",
    "grid_extent": "prior.mesh.grid_extent",
    "n_surface_samples": "prior.mesh.n_surface_samples",
    "ddim_steps": "prior.diffusion.ddim_steps",
    "input_scale": "prior.objectness.input_scale",
}


@dataclass(frozen=True)
class VerdictSettings:
    sdf_threshold: float         # δ_d: candidate points have |sdf| below it
    chamfer_threshold: float     # δ_c: a reconstruction this close to the candidate is positive
    reweight_rounds: bool        # the authors' two SDF re-weighting rounds before the cut
    min_candidate_points: int    # fewer candidate (or container) points: negative
    grid_resolution: int         # marching-cubes grid nodes per axis ...
    grid_extent: float           # ... on [-extent, extent]^3 around the candidate's centre
    n_surface_samples: int       # dense samples of the reconstructed surface for the Chamfer
    ddim_steps: int              # diffusion prior only: DDIM steps of the latent sample
    input_scale: float | str = 1.0   # our option (1.0 = paper): the centred points times this factor are the
                                     # networks' input (scene metres -> the prior's units), or "extent": each
                                     # set scaled so its largest bounding-box side is 1 (the objects' training size)

    def service_kwargs(self) -> dict:
        """Keyword arguments of `PriorService` (all fields but none else)."""
        return asdict(self)

    def differences(self, other: "VerdictSettings") -> list[str]:
        """`key: other -> self` for each setting that differs (config keys as a user writes them)."""
        return [f"{CONFIG_KEYS[f.name]}: {getattr(other, f.name)} -> {getattr(self, f.name)}"
                for f in fields(self) if getattr(self, f.name) != getattr(other, f.name)]
