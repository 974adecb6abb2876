"""How a policy learns its scene, and `ScenePolicy`: the actor as `env.rollout` or a collector runs it.

There is one way: the env writes `visit` and `scene_index` (A,) into every observation, and so
into every rollout; a `SceneFeed` reads them, loads that scene (once per visit) from the same
sequence of scenes or lazy loaders the env was given, and hands its points to the `SceneEncoder`.
The env tells nobody about its scenes. The same feed gives the trainer the scene of a rollout
(for its masks and its PPO update), in this process or from a collector worker.

`ScenePolicy` shows the feed each new visit before acting. With a `seed` (the collector workers)
its action draws come from a stream of its own, seeded by (seed, visit) at every full reset
(`full_resets` changes; a collector may show a worker's first visit twice): the global RNG is
saved and restored around each call (`torch.random.fork_rng`), so a visit's actions are the same
in whichever process runs it, and the process's global stream is left untouched. Without a seed
(one process) the draws come from the global stream.
"""
from __future__ import annotations

from typing import Callable, Sequence

import torch
from tensordict import TensorDictBase
from tensordict.nn import TensorDictModuleBase

from policies.scene_encoder import SceneEncoder
from src.core.seeding import derive_seed
from src.data.scene import Scene


def _first(td: TensorDictBase, key: str) -> int:
    """The value of a per-visit entry, (A,) or (A, T), constant over agents and steps."""
    return int(td[key].reshape(-1)[0])


class SceneFeed:
    """The scene of an observation's or rollout's visit: `show(td) -> Scene`, its points handed to `encoder`.

    `scenes` is the env's sequence of `Scene` or zero-argument loaders; `encoder` None feeds nobody.
    A feed follows one env's visits: a fresh env counts its visits from 0 again and needs a fresh feed."""

    def __init__(self, scenes: Sequence[Scene | Callable[[], Scene]], encoder: SceneEncoder | None = None) -> None:
        self.scenes, self.encoder = scenes, encoder
        self.visit: int | None = None
        self.scene: Scene | None = None

    def show(self, td: TensorDictBase) -> Scene:
        visit = _first(td, "visit")
        if visit != self.visit:
            item = self.scenes[_first(td, "scene_index")]
            self.scene = item() if callable(item) else item
            if self.encoder is not None:
                self.encoder.set_scene(torch.from_numpy(self.scene.points))
            self.visit = visit
        return self.scene

    def __getstate__(self) -> dict:
        """Sent to a collector worker without the scene it holds (the worker loads its own)."""
        return {**self.__dict__, "visit": None, "scene": None}


class ScenePolicy(TensorDictModuleBase):
    """`policy(td)` (e.g. a `DevicePolicy`), its scene shown to `feed` (None: the random policy,
    which reads no scene) on every full reset; `seed` None draws from the global RNG."""

    def __init__(self, policy: TensorDictModuleBase, feed: SceneFeed | None, seed: int | None = None) -> None:
        super().__init__()
        self.policy, self.feed, self.seed = policy, feed, None if seed is None else int(seed)
        self.in_keys = list(dict.fromkeys([*policy.in_keys, "visit", "scene_index", "full_resets"]))
        self.out_keys = list(policy.out_keys)
        self._reset, self._rng_state = None, None

    def forward(self, tensordict: TensorDictBase) -> TensorDictBase:
        if _first(tensordict, "full_resets") != self._reset:
            if self.feed is not None:
                self.feed.show(tensordict)
            if self.seed is not None:
                seed = derive_seed(self.seed, "rl-actions", _first(tensordict, "visit"))
                self._rng_state = torch.Generator().manual_seed(seed).get_state()
            self._reset = _first(tensordict, "full_resets")
        if self.seed is None:
            return self.policy(tensordict)
        with torch.random.fork_rng(devices=[]):
            torch.set_rng_state(self._rng_state)
            out = self.policy(tensordict)
            self._rng_state = torch.get_rng_state()
        return out
