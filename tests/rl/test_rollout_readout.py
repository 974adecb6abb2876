import numpy as np
import torch
from tensordict import TensorDict

from src.rl.rollout import episode_ids, keep_transitions, mask_matches_gt, rollout_stats


def _rollout(done, positive, steps):
    """A fake [A, T] rollout with the keys the readout uses."""
    a, t = done.shape
    nxt = {"done": done.unsqueeze(-1), "candidate_score": (positive.float() * 9.9).unsqueeze(-1),
           "reward": torch.where(positive, 10.0, -1.0).unsqueeze(-1), "step_count": steps.unsqueeze(-1)}
    return TensorDict({"next": TensorDict(nxt, batch_size=[a, t])}, batch_size=[a, t])


def test_episode_ids_and_stats():
    done = torch.tensor([[False, True, False, True], [False, False, False, False]])
    positive = torch.tensor([[False, True, False, False], [False, False, False, False]])
    steps = torch.tensor([[1, 2, 1, 2], [1, 2, 3, 4]])
    assert episode_ids(done).tolist() == [[0, 0, 1, 1], [0, 0, 0, 0]]
    s = rollout_stats(_rollout(done, positive, steps))
    assert s.episodes == 2 and s.successes == 1 and s.success_rate == 0.5 and s.mean_episode_length == 2.0


def test_failed_trajectories_are_dropped_only_when_many():
    a, t = 20, 4
    done = torch.zeros(a, t, dtype=torch.bool)
    done[:, -1] = True                                     # one episode per agent
    positive = torch.zeros(a, t, dtype=torch.bool)
    positive[:4, -1] = True                                # 4 successes, 16 failures
    ro = _rollout(done, positive, torch.arange(1, t + 1).expand(a, t))
    keep = keep_transitions(ro, 0.9, np.random.default_rng(0), 10)
    assert keep[:4].all()                                  # successes are always kept
    assert int(keep[4:].all(1).sum()) == 16 - round(0.9 * 16) and not (keep[4:].any(1) & ~keep[4:].all(1)).any()
    few = keep_transitions(ro[:12], 0.9, np.random.default_rng(0), 10)   # 8 failures: not more than 10, keep all
    assert few.all()
    assert not keep_transitions(ro[:12], 0.9, np.random.default_rng(0), 5).all()   # rl.ppo.drop_failed_min 5: dropped
    assert keep_transitions(ro, 0.0, np.random.default_rng(0), 10).all()


def test_mask_matches_gt():
    inst = np.r_[np.zeros(50, int), np.ones(100, int), np.full(100, 2)]
    assert mask_matches_gt(np.arange(50, 150), inst)                       # instance 1 exactly
    assert not mask_matches_gt(np.arange(0, 50), inst)                     # background only
    assert not mask_matches_gt(np.arange(100, 200), inst)                  # half of 1, half of 2: IoU 1/3 each
    assert not mask_matches_gt(np.zeros(0, int), inst)


def test_store_precision_counts_matches_and_background_masks(tmp_path):
    from src.masks.buffer import PseudoMaskBuffer
    from src.evaluation.rl import store_precision

    inst = np.r_[np.ones(100, int), np.full(100, 2), np.zeros(200, int)]
    masks = [np.arange(0, 95), np.arange(200, 400), np.r_[np.arange(100, 130), np.arange(200, 300)]]
    with PseudoMaskBuffer(tmp_path / "masks") as buffer:
        for i, idx in enumerate(masks):   # object 1; floor only; a sliver of object 2 with much floor
            assert buffer.add("room", 400, idx, 9.0 - i, 0)
        store = buffer
    store = store.reader()
    assert store_precision(store, {"room": inst}) == (3, 1, 1)
    assert store_precision(store, {"other": inst}) == (0, 0, 0)


def test_positive_masks_come_from_the_rollout_and_its_scene_alone():
    """The blocks the rollout carries expand every positive as the env's own blocks do."""
    from envs.container_geometry import expand_mask
    from envs.structure import StructurePlanes
    from src.rl.rollout import positive_flags, positive_masks
    from tests.envs.test_container_env import _env
    from tests.envs.test_structure import _walled_room

    room = _walled_room()
    env = _env(scenes=[room], floor_margin=0.02, structure=StructurePlanes())
    torch.manual_seed(0)
    rollout = env.rollout(8, break_when_any_done=False)
    base, nxt = env.base_env, rollout["next"]
    expected = []
    for a, t in torch.nonzero(positive_flags(rollout)).tolist():
        valid = nxt["valid"][a, t].numpy()
        block = base.block_index[a][base.block_valid[a]].numpy()
        expected.append(expand_mask(room.points, block, nxt["state"][a, t].numpy(), base.floor, base.max_height,
                                    nxt["point_index"][a, t].numpy()[valid], nxt["candidate"][a, t].numpy()[valid]))
    got = positive_masks(rollout, room)
    assert len(got) == len(expected) > 0
    for (indices, _), ref in zip(got, expected):
        np.testing.assert_array_equal(indices, ref)
