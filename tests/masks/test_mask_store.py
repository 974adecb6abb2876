import numpy as np
import pytest

from src.core.errors import GrabsError
from src.masks.buffer import PseudoMaskBuffer
from src.masks.store import PseudoMaskStore, merge_mask


def _mask(n, idx):
    m = np.zeros(n, dtype=bool)
    m[list(idx)] = True
    return m


def test_merge_rules():
    n = 100
    masks, scores, hits = np.zeros((0, n), dtype=bool), np.zeros(0, np.float32), np.zeros(0, np.int32)
    masks, scores, hits, kept = merge_mask(masks, scores, hits, _mask(n, range(0, 40)), 9.0)
    assert kept and len(scores) == 1 and hits.tolist() == [1]
    # IoU 30/50 = 0.6 >= 0.5 with a lower score: rejected, a hit on the stored one; with a higher
    # score: replaces it, with the hits of the one it replaced
    masks, scores, hits, kept = merge_mask(masks, scores, hits, _mask(n, range(10, 50)), 8.0)
    assert not kept and scores.tolist() == [9.0] and hits.tolist() == [2]
    masks, scores, hits, kept = merge_mask(masks, scores, hits, _mask(n, range(10, 50)), 9.5)
    assert kept and scores.tolist() == [9.5] and masks[0, 45] and not masks[0, 5] and hits.tolist() == [3]
    # disjoint: added
    masks, scores, hits, kept = merge_mask(masks, scores, hits, _mask(n, range(60, 70)), 7.0)
    assert kept and len(scores) == 2 and hits.tolist() == [3, 1]
    # a small mask > 80% inside a stored one (IoU < 0.5): dropped, no hit (a part is not a re-find)
    masks, scores, hits, kept = merge_mask(masks, scores, hits, _mask(n, range(10, 20)), 9.9)
    assert not kept and len(scores) == 2 and hits.tolist() == [3, 1]
    # a large mask containing a stored small one: the small one goes, the large one stays
    masks, scores, hits, kept = merge_mask(masks, scores, hits, _mask(n, range(55, 95)), 6.0)
    assert kept and sorted(scores.tolist()) == [6.0, 9.5] and sorted(hits.tolist()) == [1, 3]
    # an empty mask is never stored
    assert not merge_mask(masks, scores, hits, np.zeros(n, bool), 10.0)[3]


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
    masks, scores, hits = np.stack([big, old]), np.array([5.0, 1.0], np.float32), np.array([1, 2], np.int32)
    out, out_scores, out_hits, kept = merge_mask(masks, scores, hits, new, 9.0, containment=0.8)
    assert not kept and out.shape == (2, n) and (out == masks).all() and (out_scores == scores).all()
    assert (out_hits == hits).all()


def test_min_hits_keeps_the_masks_found_again(tmp_path):
    """`rl.masks.min_hits`: the read side holds only masks found by that many positives; a scene left
    with none is not listed; files written before hit counts read as found once."""
    from src.baselines.containers import merged_masks
    from src.core.atomic import save_npz

    with PseudoMaskBuffer(tmp_path / "pm") as buffer:
        buffer.add("room_1", 100, np.arange(0, 40), 9.0, 0)
        buffer.add("room_1", 100, np.arange(2, 40), 8.0, 0)                   # a re-find (IoU 0.95, lower score)
        buffer.add("room_1", 100, np.arange(1, 40), 9.5, 1)                   # a better re-find: replaces, 3 hits
        buffer.add("room_1", 100, np.arange(60, 80), 7.0, 1)                  # found once
        buffer.add("room_2", 50, np.arange(10, 20), 9.9, 1)                   # found once
    every, again = PseudoMaskStore(tmp_path / "pm"), PseudoMaskStore(tmp_path / "pm", min_hits=2)
    assert every.count() == 3 and every.hits("room_1").tolist() == [3, 1]
    assert again.scene_ids() == ["room_1"] and again.count() == 1 and again.hits("room_1").tolist() == [3]
    masks, scores = again.load("room_1")
    assert masks.sum() == 39 and scores.tolist() == [9.5] and again.sample(2)[0]["hits"].tolist() == [3]
    save_npz(tmp_path / "pm" / "scenes" / "room_1.npz", bits=np.packbits(masks, axis=1), n_points=np.int64(100),
             scores=scores, version=np.int64(0))                            # a file without hit counts
    assert PseudoMaskStore(tmp_path / "pm").hits("room_1").tolist() == [1]
    assert PseudoMaskStore(tmp_path / "pm", min_hits=2).scene_ids() == []
    found = [(np.arange(0, 40), 9.0), (np.arange(2, 40), 8.0), (np.arange(60, 80), 7.0)]
    assert len(merged_masks(found, 100)[0]) == 2 and merged_masks(found, 100, min_hits=2)[0].sum() == 40
    with pytest.raises(GrabsError, match="min_hits must be an integer >= 1"):
        PseudoMaskStore(tmp_path / "pm", min_hits=0)
