"""policies/scene_policy.py: the one way a policy learns its scene, from the observations' visit."""
from __future__ import annotations

import numpy as np
import torch
from tensordict import TensorDict

from policies import ACTION_KEYS, DevicePolicy
from policies.scene_policy import SceneFeed, ScenePolicy
from src.core.device import CPU
from src.data.datasets import SceneSequence
from src.data.scene import Scene
from tests.policies.test_policies import A, build, make_obs


def _scene(i: int, n: int = 500) -> Scene:
    points = np.random.default_rng(i).uniform(0, 4, (n, 3)).astype(np.float32)
    return Scene(f"s{i}", points, np.zeros(n, int), np.zeros(n, int))


def _obs(visit: int, scene_index: int, full_resets: int) -> TensorDict:
    keys = {"visit": visit, "scene_index": scene_index, "full_resets": full_resets}
    return TensorDict({**make_obs(A), **{k: torch.full((A,), v) for k, v in keys.items()}}, batch_size=[A])


def test_the_feed_loads_each_visits_scene_once_and_shows_it_to_the_encoder():
    loads = []

    def loader(i):
        return lambda: loads.append(i) or _scene(i)

    scenes = SceneSequence([loader(0), loader(1)])
    enc, _, _ = build("pointnet")
    feed = SceneFeed(scenes, enc)
    assert scenes[1] is scenes[1] and loads == [1]            # the sequence keeps the last scene loaded
    for visit, index in ((0, 1), (0, 1), (1, 0), (2, 0)):
        scene = feed.show(_obs(visit, index, visit + 1))
        assert scene.scene_id == f"s{index}"
        assert torch.equal(enc.scene, torch.from_numpy(scene.points))
    assert loads == [1, 0]                                   # visit 0 shared the kept scene 1; visits 1, 2 scene 0


def test_a_scene_policy_without_a_seed_draws_from_the_global_stream():
    enc, actor, _ = build("pointnet")
    feed = SceneFeed([_scene(0)], enc)
    outs = []
    for run in (DevicePolicy(actor, CPU), ScenePolicy(DevicePolicy(actor, CPU), feed)):
        torch.manual_seed(3)
        with torch.no_grad():
            outs.append(run(_obs(0, 0, 1)))
    assert feed.visit == 0 and torch.equal(enc.scene, torch.from_numpy(_scene(0).points))
    for key in ACTION_KEYS:
        assert torch.equal(outs[0][key], outs[1][key])


def _load(log: list, i: int) -> Scene:
    log.append(i)
    return _scene(i)


def test_copies_of_a_scene_sequence_in_one_process_share_the_scene_they_keep():
    """A collector worker unpickles the env's and the policy's copies apart: they load a scene once."""
    import pickle
    from functools import partial

    scenes = SceneSequence([partial(_load, [], 0), partial(_load, [], 1)])
    env_copy, policy_copy = (pickle.loads(pickle.dumps(scenes)) for _ in range(2))
    assert env_copy[1] is policy_copy[1]
    loads = lambda seq: seq.items[1].args[0]         # noqa: E731 (each copy logs into its own list)
    assert loads(env_copy) == [1] and loads(policy_copy) == [] and loads(scenes) == []
    assert scenes[1] is env_copy[1]                    # and the original in this process too
    other = SceneSequence([partial(_load, [], 1)])
    assert other[0] is not env_copy[1]                 # another sequence keeps its own
