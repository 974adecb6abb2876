"""`ScenePolicy`: the actor as a collector worker runs it, away from the trainer's env.

In one process the env tells the `SceneEncoder` about every new scene (a scene listener). A
torchrl collector worker builds its env and receives its copy of the policy separately, so the
policy finds its scene itself: the env writes `visit` and `scene_index` (A,) into every
observation, and on a new visit this module loads that scene from the same lazy loaders and hands
it to the encoder.

Its action draws come from a stream of its own, seeded by (seed, visit) at every full reset
(`full_resets` changes; a collector may show a worker's first visit twice): the
global RNG is saved and restored around each call (`torch.random.fork_rng`), so a visit's actions
are the same in whichever process runs it, and the process's global stream is left untouched.
"""
from __future__ import annotations

from typing import Callable, Sequence

import torch
from tensordict import TensorDictBase
from tensordict.nn import TensorDictModuleBase

from policies.scene_encoder import SceneEncoder
from src.core.seeding import derive_seed
from src.data.scene import Scene


class ScenePolicy(TensorDictModuleBase):
    """`policy(td)` (e.g. a `DevicePolicy`), fed its scene by the observations' `visit` / `scene_index`.

    `encoder` is the policy's SceneEncoder (None for the parameter-free random policy);
    `scenes` the env's sequence of `Scene` or zero-argument loaders."""

    def __init__(self, policy: TensorDictModuleBase, encoder: SceneEncoder | None,
                 scenes: Sequence[Scene | Callable[[], Scene]], seed: int) -> None:
        super().__init__()
        self.policy, self.encoder, self.scenes, self.seed = policy, encoder, scenes, int(seed)
        self.in_keys = list(dict.fromkeys([*policy.in_keys, "visit", "scene_index", "full_resets"]))
        self.out_keys = list(policy.out_keys)
        self._visit, self._reset, self._rng_state = None, None, None

    def _start_visit(self, visit: int, scene_index: int) -> None:
        if self.encoder is not None and visit != self._visit:
            item = self.scenes[scene_index]
            scene = item() if callable(item) else item
            self.encoder.set_scene(torch.from_numpy(scene.points))
        self._rng_state = torch.Generator().manual_seed(derive_seed(self.seed, "rl-actions", visit)).get_state()
        self._visit = visit

    def forward(self, tensordict: TensorDictBase) -> TensorDictBase:
        first = lambda key: int(tensordict[key].reshape(-1)[0])      # noqa: E731 (constant over agents)
        if first("full_resets") != self._reset:
            self._start_visit(first("visit"), first("scene_index"))
            self._reset = first("full_resets")
        with torch.random.fork_rng(devices=[]):
            torch.set_rng_state(self._rng_state)
            out = self.policy(tensordict)
            self._rng_state = torch.get_rng_state()
        return out
