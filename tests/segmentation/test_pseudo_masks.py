import numpy as np
import pytest

from src.core.errors import GrabsError
from src.core.mask_buffer import PseudoMaskBuffer
from src.core.pseudo_masks import PseudoMaskStore, merge_mask


def _mask(n, idx):
    m = np.zeros(n, dtype=bool)
    m[list(idx)] = True
    return m


def test_merge_rules():
    n = 100
    masks, scores = np.zeros((0, n), dtype=bool), np.zeros(0, np.float32)
    masks, scores, kept = merge_mask(masks, scores, _mask(n, range(0, 40)), 9.0)
    assert kept and len(scores) == 1
    # IoU 30/50 = 0.6 >= 0.5 with a lower score: rejected; with a higher score: replaces it
    masks, scores, kept = merge_mask(masks, scores, _mask(n, range(10, 50)), 8.0)
    assert not kept and scores.tolist() == [9.0]
    masks, scores, kept = merge_mask(masks, scores, _mask(n, range(10, 50)), 9.5)
    assert kept and scores.tolist() == [9.5] and masks[0, 45] and not masks[0, 5]
    # disjoint: added
    masks, scores, kept = merge_mask(masks, scores, _mask(n, range(60, 70)), 7.0)
    assert kept and len(scores) == 2
    # a small mask > 80% inside a stored one (IoU < 0.5): dropped
    masks, scores, kept = merge_mask(masks, scores, _mask(n, range(10, 20)), 9.9)
    assert not kept and len(scores) == 2
    # a large mask containing a stored small one: the small one goes, the large one stays
    masks, scores, kept = merge_mask(masks, scores, _mask(n, range(55, 95)), 6.0)
    assert kept and sorted(scores.tolist()) == [6.0, 9.5]
    # an empty mask is never stored
    assert not merge_mask(masks, scores, np.zeros(n, bool), 10.0)[2]


def test_the_read_side_is_a_replay_buffer_that_refreshes(tmp_path):
    from torchrl.data import ReplayBuffer

    buffer = PseudoMaskBuffer(tmp_path / "pm")
    store = PseudoMaskStore(tmp_path / "pm")
    assert store.scene_ids() == [] and store.load("room_1")[0].shape == (0, 0)
    assert buffer.add("room_1", 1000, np.arange(100, 300), 9.2, 0)            # point indices
    assert buffer.add("room_1", 1000, _mask(1000, range(500, 700)), 8.1, 0)   # or a bool mask
    assert not buffer.add("room_1", 1000, np.arange(110, 300), 9.0, 0)       # same object, lower score
    buffer.flush()
    assert store.scene_ids() == [] and store.refresh() == 1                   # flushed masks, seen on refresh
    masks, scores = store.load("room_1")
    assert isinstance(store.buffer, ReplayBuffer) and store.buffer[0]["scene_id"] == "room_1"
    assert masks.shape == (2, 1000) and masks.sum(1).tolist() == [200, 200]
    assert np.allclose(scores, [9.2, 8.1]) and store.count() == 2 and store.sample(3)[0]["scene_id"] == "room_1"
    assert buffer.add("room_2", 50, np.arange(10, 40), 9.9, 1)
    buffer.close()
    assert store.refresh() == 2 and PseudoMaskStore(tmp_path / "pm").scene_ids() == ["room_1", "room_2"]
    assert not list((tmp_path / "pm" / "scenes").glob(".*"))             # atomic writes leave no temporaries


def test_merge_thresholds_come_from_config(tmp_path):
    from src.core.config import load_config

    cfg = load_config(["experiment=smoke", "rl.masks.merge_iou=0.9", "rl.masks.containment=0.95"]).rl.masks
    a, b = np.arange(0, 40), np.arange(10, 50)                            # IoU 0.6: one object at the paper's 0.5
    with PseudoMaskBuffer(tmp_path / "paper") as paper:
        assert paper.add("s", 100, a, 9.0, 0) and not paper.add("s", 100, b, 8.0, 0)
        assert paper.add("s", 100, np.arange(60, 80), 7.0, 0)
        assert not paper.add("s", 100, np.r_[np.arange(60, 69), 90], 7.5, 0)   # 90% inside: dropped at 0.8
    with PseudoMaskBuffer(tmp_path / "buf", capacity=10, max_scene_points=128, merge_iou=cfg.merge_iou,
                          containment=cfg.containment) as buf:
        assert buf.add("s", 100, a, 9.0, 0) and buf.add("s", 100, b, 8.0, 0)  # below 0.9: two masks
        assert buf.add("s", 100, np.arange(60, 80), 7.0, 0)
        assert buf.add("s", 100, np.r_[np.arange(60, 69), 90], 7.5, 0)       # 90% inside: kept below 0.95
    with pytest.raises(GrabsError, match="merge thresholds"):
        PseudoMaskBuffer(tmp_path / "bad", merge_iou=1.5)


def test_store_errors(tmp_path):
    with pytest.raises(GrabsError, match="not a pseudo-mask store"):
        PseudoMaskStore(tmp_path / "missing")
    buffer = PseudoMaskBuffer(tmp_path / "pm")
    with pytest.raises(GrabsError, match=r"indices outside \[0, 10\)"):
        buffer.add("s", 10, np.array([3, 12]), 9.0, 0)
    with pytest.raises(GrabsError, match="cannot name a file"):
        buffer.add("../evil", 10, np.array([1]), 9.0, 0)
    buffer.add("s", 10, np.array([1, 2, 3]), 9.0, 0)
    with pytest.raises(GrabsError, match="stored masks cover 10 points"):
        buffer.add("s", 12, np.array([5, 6]), 9.0, 0)
    buffer.close()
    store = PseudoMaskStore(tmp_path / "pm")
    with pytest.raises(GrabsError, match="cannot name a file"):
        store.load("../evil")
    (tmp_path / "pm" / "scenes" / "s.npz").write_bytes(b"not a zip")
    with pytest.raises(GrabsError, match="s.npz: corrupt pseudo-mask file"):
        store.refresh()


def test_merge_leaves_the_list_unchanged_when_the_new_mask_is_dropped():
    """A mask that beats a stored one on IoU but lies inside a third is dropped, and the one it
    beat stays (the returned list is the input)."""
    n = 100
    big = np.zeros(n, bool); big[:100] = True
    old = np.zeros(n, bool); old[:40] = True
    new = np.zeros(n, bool); new[:45] = True
    masks, scores = np.stack([big, old]), np.array([5.0, 1.0], np.float32)
    out, out_scores, kept = merge_mask(masks, scores, new, 9.0, containment=0.8)
    assert not kept and out.shape == (2, n) and (out == masks).all() and (out_scores == scores).all()
