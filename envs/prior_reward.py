"""`PriorReward`: the reward transform. It asks the priors service (never a model directly) for
the verdict on every agent's new container (docs/design.md §2).

Writes into the step's "next" data:
    reward           (A, 1) float32  `positive` (+10) on a positive verdict, else `negative` (-1)
    terminated/done  (A, 1) bool     set on a positive verdict (the episode ends)
    candidate        (A, K) bool     the service's candidate mask over the observation's slots
    candidate_score  (A, 1) float32  10 - Chamfer for positives, 0 otherwise
    chamfer          (A, 1) float32  the verdict's Chamfer distance (inf: nothing reconstructed)
The scene (id, superpoints, and for the oracle the instance labels) comes from the base env; every
check of the verdict is the service's (`priors/verdict_settings.py`).
"""
from __future__ import annotations

import numpy as np
import torch
from tensordict import TensorDictBase
from torchrl.data import Binary, Composite, Unbounded
from torchrl.envs import Transform


class PriorReward(Transform):
    def __init__(self, service, positive: float = 10.0, negative: float = -1.0):
        super().__init__(in_keys=[], out_keys=[])
        self.service, self.positive, self.negative = service, float(positive), float(negative)
        self.scored = 0      # containers scored (for logs)

    @property
    def _env(self):
        return self.parent.base_env

    def _blank(self, td: TensorDictBase) -> TensorDictBase:
        a, k = td["valid"].shape
        td.set("candidate", torch.zeros(a, k, dtype=torch.bool))
        td.set("candidate_score", torch.zeros(a, 1))
        td.set("chamfer", torch.full((a, 1), float("inf")))
        return td

    def _reset(self, tensordict: TensorDictBase, tensordict_reset: TensorDictBase) -> TensorDictBase:
        return self._blank(tensordict_reset)

    def _call(self, next_tensordict: TensorDictBase) -> TensorDictBase:
        scene = self._env.scene
        if hasattr(self.service, "register"):                  # the oracle (diagnostics only); a dict entry, cheap
            self.service.register(scene.scene_id, scene.instance, scene.points)
        index = next_tensordict["point_index"].numpy()
        # the scene's superpoints, for the service's vote (`rl.reward.superpoint_vote`: its settings decide)
        superpoints = None if scene.superpoints is None else scene.superpoints[index]
        scores = self.service.score(next_tensordict["points"], next_tensordict["valid"], scene_id=scene.scene_id,
                                    states=next_tensordict["state"].numpy(), superpoints=superpoints, point_index=index)
        self.scored += len(scores.positive)
        positive = torch.from_numpy(np.asarray(scores.positive, dtype=bool)).unsqueeze(1)
        reward = torch.where(positive, torch.tensor(self.positive), torch.tensor(self.negative))
        next_tensordict.set("reward", reward.to(torch.float32))
        next_tensordict.set("terminated", next_tensordict["terminated"] | positive)
        next_tensordict.set("done", next_tensordict["done"] | positive)
        next_tensordict.set("candidate", torch.from_numpy(np.asarray(scores.mask, dtype=bool)) & next_tensordict["valid"])
        next_tensordict.set("candidate_score", torch.from_numpy(np.asarray(scores.score, np.float32)).unsqueeze(1))
        next_tensordict.set("chamfer", torch.from_numpy(np.asarray(scores.chamfer, np.float32)).unsqueeze(1))
        return next_tensordict

    def transform_observation_spec(self, observation_spec: Composite) -> Composite:
        a, k = observation_spec["valid"].shape
        observation_spec["candidate"] = Binary(n=k, shape=(a, k), dtype=torch.bool)
        observation_spec["candidate_score"] = Unbounded((a, 1), dtype=torch.float32)
        observation_spec["chamfer"] = Unbounded((a, 1), dtype=torch.float32)
        return observation_spec
