import numpy as np
import pytest
import torch
from tensordict import TensorDict
from torchrl.envs.utils import check_env_specs

from envs.container_env import ContainerEnv
from envs.container_geometry import expand_mask
from envs.prior_reward import PriorReward
from priors.oracle import OraclePrior
from priors.service import ContainerScores
from src.data.scene import Scene
from src.core.errors import GrabsError
from torchrl.envs import Compose, StepCounter, TransformedEnv


def _room(seed=0, n=3000):
    """A 4 x 4 floor with three 0.5-wide boxes of points (instances 1-3)."""
    rng = np.random.default_rng(seed)
    floor = np.c_[rng.uniform(0, 4, (n, 2)), np.zeros(n)]
    boxes, inst = [], []
    for i, (x, y) in enumerate([(1.0, 1.0), (3.0, 1.0), (2.0, 3.0)], start=1):
        boxes.append(np.c_[rng.uniform(x - 0.25, x + 0.25, 400), rng.uniform(y - 0.25, y + 0.25, 400), rng.uniform(0, 0.5, 400)])
        inst.append(np.full(400, i))
    points = np.concatenate([floor] + boxes).astype(np.float32)
    instance = np.concatenate([np.zeros(n, int)] + inst)
    return Scene(f"room{seed}", points, instance, (instance > 0).astype(int))


def _env(scenes=None, service=None, n_agents=4, k=256, max_steps=8, **kw):
    base = ContainerEnv(scenes or [_room(0), _room(1)], n_agents=n_agents, n_points=k, max_height=None, **kw)
    return TransformedEnv(base, Compose(PriorReward(service or OraclePrior(coverage=0.9, purity=0.8)),
                                        StepCounter(max_steps=max_steps)))


def _actions(env, move, size):
    a = env.base_env.n_agents
    return TensorDict({"action": {"move": torch.full((a,), move), "size": torch.full((a,), size)}}, batch_size=[a])


def test_specs_and_rollout_shapes():
    env = _env()
    check_env_specs(env)
    td = env.rollout(8, auto_reset=True, break_when_any_done=False)
    assert td.batch_size == (4, 8)
    assert td["points"].shape == (4, 8, 256, 3) and td["valid"].dtype == torch.bool
    assert (td["next", "step_count"] <= 8).all()
    pts, valid = td["points"], td["valid"]
    assert (pts[~valid] == 0).all() and (valid.sum(-1) > 50).all()


def test_observation_is_the_container():
    env = _env()
    td = env.reset()
    base = env.base_env
    for a in range(4):
        idx = td["point_index"][a][td["valid"][a]]
        xyz = torch.from_numpy(base.scene.points)[idx]
        cx, cy, r = td["state"][a].tolist()
        assert (((xyz[:, 0] - cx) ** 2 + (xyz[:, 1] - cy) ** 2) < r ** 2 + 1e-6).all()
        assert torch.allclose(td["points"][a][td["valid"][a]][:, :2], xyz[:, :2] - torch.tensor([cx, cy]), atol=1e-5)
    # containers start on their anchors with the initial radius
    assert torch.allclose(td["container"][:, :2], torch.zeros(4, 2)) and (td["container"][:, 2] == 1.5).all()


def test_floor_margin_leaves_the_floor_out():
    td = _env().reset()
    z = td["points"][..., 2][td["valid"]]
    assert (z == 0).any()                                  # the floor is in the plain containers
    td = _env(floor_margin=0.02).reset()
    valid = td["valid"]
    assert (td["points"][..., 2][valid] > 0.02).all() and (valid.sum(-1) > 50).all()
    idx = td["point_index"][valid]
    assert (torch.from_numpy(_room(0).instance)[idx] > 0).all()  # only box points remain in this room


def test_moves_resizes_and_rejections():
    env = _env(block_radius=0.35, init_radius=1.0, min_radius=0.15, max_radius=1.5, min_points=5)
    td = env.reset()
    start = td["state"].clone()
    td = env.step(td.update(_actions(env, 1, 1)))["next"]          # +x by 0.3, radius x 0.75
    assert torch.allclose(td["state"][:, 0], start[:, 0] + 0.3) and torch.allclose(td["state"][:, 2], start[:, 2] * 0.75)
    td = env.step(td.update(_actions(env, 1, 0)))["next"]          # a second +x would leave the block: rejected
    assert torch.allclose(td["state"][:, 0], start[:, 0] + 0.3)
    env2 = _env(min_points=4000)                                    # every move would leave too few points
    td = env2.reset()
    before = td["state"].clone()
    assert torch.equal(env2.step(td.update(_actions(env2, 3, 1)))["next", "state"], before)


def test_partial_reset_changes_only_the_reset_agents():
    env = _env()
    td = env.reset()
    td = env.step(td.update(_actions(env, 1, 1)))["next"]
    moved = td["state"].clone()
    mask = torch.tensor([True, False, True, False]).unsqueeze(1)
    scene = env.base_env.scene
    out = env.reset(td.clone().set("_reset", mask))
    assert env.base_env.scene is scene                             # same scene
    assert torch.equal(out["state"][~mask.squeeze(1)], moved[~mask.squeeze(1)])
    assert torch.equal(out["point_index"][1], td["point_index"][1])
    assert torch.allclose(out["container"][mask.squeeze(1), :2], torch.zeros(2, 2))
    assert (out["step_count"][mask.squeeze(1)] == 0).all() and (out["step_count"][~mask.squeeze(1)] == 1).all()


def test_same_seed_same_rollout_and_scene_order():
    runs = []
    for _ in range(2):
        torch.manual_seed(0)                       # random actions come from torch's generator
        runs.append(_env(seed=3).rollout(8, auto_reset=True, break_when_any_done=False))
    assert torch.equal(runs[0]["action", "move"], runs[1]["action", "move"])
    assert torch.equal(runs[0]["point_index"], runs[1]["point_index"])
    torch.manual_seed(0)
    other = _env(seed=4).rollout(8, auto_reset=True, break_when_any_done=False)
    assert not torch.equal(other["point_index"], runs[0]["point_index"])   # the env's own seed matters
    env = _env(scenes=[_room(i) for i in range(3)], seed=5)
    order = [env.reset() is not None and env.base_env.scene.scene_id for _ in range(6)]
    assert sorted(order[:3]) == ["room0", "room1", "room2"] and sorted(order[3:]) == ["room0", "room1", "room2"]
    env.base_env.restore_state(_env(scenes=[_room(i) for i in range(3)], seed=5).base_env.checkpoint_state())
    assert [env.reset() is not None and env.base_env.scene.scene_id for _ in range(3)] == order[:3]


class _StubService:
    """Interface double: agent 0's container is positive, with the first 60 valid slots as mask."""

    def __init__(self):
        self.calls = 0

    def score(self, points, valid, scene_id=None, states=None, superpoints=None, point_index=None):
        self.calls += 1
        b, k = valid.shape
        out = ContainerScores.negative(b, k)
        out.positive[0], out.chamfer[0], out.score[0] = True, 0.05, 9.95
        out.mask[0] = np.asarray(valid[0]) & (np.cumsum(np.asarray(valid[0])) <= 60)
        return out


def test_reward_transform_writes_verdicts_and_terminates():
    service = _StubService()
    env = _env(service=service)
    td = env.reset()
    nxt = env.step(td.update(_actions(env, 0, 0)))["next"]
    assert service.calls == 1
    assert nxt["reward"].squeeze(1).tolist() == [10.0, -1.0, -1.0, -1.0]
    assert nxt["terminated"].squeeze(1).tolist() == [True, False, False, False] and nxt["done"][0]
    assert nxt["candidate"][0].sum() == 60 and not nxt["candidate"][1:].any()
    assert torch.isclose(nxt["candidate_score"][0, 0], torch.tensor(9.95))


def test_reward_values_come_from_config():
    from envs.build import make_env
    from src.core.config import load_config

    cfg = load_config(["experiment=smoke", "rl.n_agents=4", "rl.reward.positive=3.5", "rl.reward.negative=-0.25"])
    env = make_env(cfg, [_room(0)], _StubService())
    nxt = env.step(env.reset().update(_actions(env, 0, 0)))["next"]
    assert nxt["reward"].squeeze(1).tolist() == [3.5, -0.25, -0.25, -0.25]


def test_expand_mask_identity_and_nearest_slot():
    rng = np.random.default_rng(0)
    xyz = rng.uniform(0, 1, (500, 3)).astype(np.float32)
    block = np.arange(500)
    state = np.array([0.5, 0.5, 0.3], np.float32)
    inside = np.flatnonzero(((xyz[:, :2] - 0.5) ** 2).sum(1) < 0.09)
    left = inside[xyz[inside, 0] < 0.5]
    assert np.array_equal(expand_mask(xyz, block, state, 0.0, None, inside, np.isin(inside, left)), np.sort(left))
    slots = inside[::3]                                   # a sample of the container's points
    out = expand_mask(xyz, block, state, 0.0, None, slots, xyz[slots, 0] < 0.5)
    assert set(slots[xyz[slots, 0] < 0.5]) <= set(out) and set(out) <= set(inside)
    assert np.mean(xyz[out, 0] < 0.5) > 0.9


def test_bad_inputs():
    with pytest.raises(GrabsError, match="at least one scene"):
        ContainerEnv([], n_agents=2)
    tiny = Scene("tiny", np.zeros((10, 3), np.float32), np.zeros(10, int), np.zeros(10, int))
    with pytest.raises(GrabsError, match="tiny"):
        ContainerEnv([tiny], n_agents=2).reset()
