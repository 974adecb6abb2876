import gc
import json
import os
import signal

import numpy as np
import pytest

from src.core.errors import GrabsError
from src.masks.buffer import PseudoMaskBuffer
from src.core.atomic import save_npz
from src.masks.store import PseudoMaskStore, merge_mask, open_folder

SIZES = {"room_a": 300, "room_b": 420, "room_c": 257}


def _store(root):
    store = PseudoMaskStore(root)
    return {s: (*store.load(s), store.hits(s)) for s in store.scene_ids()}


def _same_store(a, b):
    assert sorted(a) == sorted(b)
    for s in a:
        assert all(np.array_equal(x, y) for x, y in zip(a[s], b[s])), s


def _entries(buf):
    return {k: v.numpy().copy() for k, v in buf.entries().items()} if len(buf.entries()) else {}


def _same_entries(a, b):
    assert sorted(a) == sorted(b)
    for k in a:
        assert np.array_equal(a[k], b[k]), k


def _replay(entries, scene_ids):
    """The merged masks the rule gives when fed the stream's entries in order (streams that never wrapped)."""
    merged: dict = {}
    for sc, bits, n, score in zip(entries["scene"], entries["bits"], entries["n_points"], entries["score"]):
        sid, n = scene_ids[sc], int(n)
        masks, scores, hits = merged.get(sid, (np.zeros((0, n), bool), np.zeros(0, np.float32), np.zeros(0, np.int32)))
        masks, scores, hits, _ = merge_mask(masks, scores, hits, np.unpackbits(bits, count=n).astype(bool), float(score))
        merged[sid] = (masks, scores, hits)
    return merged


def _random_adds(buf, rng, n, iteration=0):
    for _ in range(n):
        sid = rng.choice(list(SIZES))
        start, size = rng.integers(0, SIZES[sid] - 60), rng.integers(10, 60)
        buf.add(sid, SIZES[sid], np.arange(start, start + size), float(9 + rng.random()), iteration)


def _drop(buf):
    """A simulated crash: the process's files close (its lock goes), nothing is flushed."""
    buf._lock.release()
    gc.collect()


def test_merge_rules_and_stream(tmp_path):
    buf = PseudoMaskBuffer(tmp_path / "pm", capacity=50, max_scene_points=512)
    n = SIZES["room_a"]
    assert buf.add("room_a", n, np.arange(0, 40), 9.0, 1)
    assert not buf.add("room_a", n, np.arange(10, 50), 8.0, 1)       # IoU 0.6, lower score
    assert buf.add("room_a", n, np.arange(10, 50), 9.5, 2)           # IoU 0.6, higher: replaces
    assert not buf.add("room_a", n, np.arange(12, 20), 9.9, 2)       # > 80 % inside a stored mask
    assert buf.add("room_b", SIZES["room_b"], np.arange(100, 200), 9.1, 3)
    assert buf.add("room_b", SIZES["room_b"], np.arange(90, 300), 9.0, 3)  # contains the first: it goes
    assert len(buf) == 6 and buf.n_masks() == 2 and buf.scene_ids() == ["room_a", "room_b"]
    assert PseudoMaskStore(tmp_path / "pm").scene_ids() == []        # nothing on disk before flush
    buf.flush()
    store = _store(tmp_path / "pm")
    assert store["room_a"][1].tolist() == [9.5] and np.flatnonzero(store["room_a"][0][0]).tolist() == list(range(10, 50))
    assert store["room_b"][1].tolist() == [9.0] and store["room_b"][0].sum() == 210
    e = _entries(buf)
    assert e["scene"].tolist() == [0, 0, 0, 0, 1, 1] and e["iteration"].tolist() == [1, 1, 2, 2, 3, 3]
    assert e["bits"].shape == (6, 64) and np.allclose(e["score"], [9.0, 8.0, 9.5, 9.9, 9.1, 9.0])
    assert np.flatnonzero(np.unpackbits(e["bits"][1], count=e["n_points"][1])).tolist() == list(range(10, 50))
    assert buf.sample(4)["bits"].shape == (4, 64)


def test_flush_reopen_and_crash_before_flush(tmp_path, rng):
    from torchrl.data import LazyMemmapStorage

    root = tmp_path / "pm"
    buf = PseudoMaskBuffer(root, capacity=200, max_scene_points=512)
    _random_adds(buf, rng, 40)
    buf.flush()
    entries, store, n_masks = _entries(buf), _store(root), buf.n_masks()
    _same_store(store, _replay(entries, buf.scene_ids()))
    _random_adds(buf, rng, 25, iteration=1)                            # never flushed
    _same_store(_store(root), store)                                   # readable while open, unchanged
    _drop(buf)
    buf = PseudoMaskBuffer.open(root)
    assert len(buf) == 40 and buf.n_masks() == n_masks and buf.capacity == 200
    _same_entries(_entries(buf), entries)
    _same_store(_store(root), store)
    s = LazyMemmapStorage(200, scratch_dir=root / "stream")            # plain torchrl reload of the stream
    s.loads(root / "stream")
    assert len(s) == 40 and np.array_equal(s.get(np.arange(40))["bits"].numpy(), entries["bits"])
    _random_adds(buf, rng, 10, iteration=2)                            # resumes appending
    buf.close()
    buf = PseudoMaskBuffer(root)
    assert len(buf) == 50 and _entries(buf)["iteration"][-10:].tolist() == [2] * 10
    _same_store(_store(root), _replay(_entries(buf), buf.scene_ids()))


@pytest.mark.parametrize("where", ["before_commit", "after_commit"])
def test_kill_inside_flush(tmp_path, rng, monkeypatch, where):
    import src.masks.buffer as mb

    ref = PseudoMaskBuffer(tmp_path / "ref", capacity=30, max_scene_points=512)
    buf = PseudoMaskBuffer(tmp_path / "pm", capacity=30, max_scene_points=512)
    seed = int(rng.integers(1 << 30))
    for b in (ref, buf):
        _random_adds(b, np.random.default_rng(seed), 20)
        b.flush()
    before = (_entries(buf), _store(tmp_path / "pm"))
    for b in (ref, buf):
        _random_adds(b, np.random.default_rng(seed + 1), 25, iteration=1)   # wraps the stream
    ref.flush()

    def boom(*a, **k):
        raise KeyboardInterrupt("killed")
    if where == "before_commit":
        real = mb.write_json
        monkeypatch.setattr(mb, "write_json", lambda p, x: boom() if (x.get("last") or {}).get("phase") == "apply"
                            else real(p, x))
    else:
        monkeypatch.setattr(buf, "_redo", boom)
    with pytest.raises(KeyboardInterrupt):
        buf.flush()
    monkeypatch.undo()
    _drop(buf)
    buf = PseudoMaskBuffer(tmp_path / "pm")
    want = before if where == "before_commit" else (_entries(ref), _store(tmp_path / "ref"))
    _same_entries(_entries(buf), want[0])
    _same_store(_store(tmp_path / "pm"), want[1])
    assert [p.name for p in (tmp_path / "pm").glob("flush-*.npz")] == [f"flush-{1 if where == 'before_commit' else 2}.npz"]
    if where == "after_commit":
        assert len(buf) == 30 and _entries(buf)["iteration"][-25:].tolist() == [1] * 25


@pytest.mark.parametrize("reopen", [False, True])
def test_rollback_undoes_the_last_flush(tmp_path, rng, monkeypatch, reopen):
    root = tmp_path / "pm"
    buf = PseudoMaskBuffer(root, capacity=30, max_scene_points=512)
    _random_adds(buf, rng, 20)
    buf.flush()
    total, before = buf.total, (_entries(buf), _store(root), buf.scene_ids(), buf.n_masks())
    _random_adds(buf, rng, 14, iteration=1)                            # wraps the stream, rewrites scenes
    buf.add("room_new", 100, np.arange(10, 50), 9.9, 1)                # and adds a scene
    buf.flush()
    assert buf.total == 35 and len(buf) == 30 and (root / "scenes" / "room_new.npz").exists()
    buf.rollback(buf.total)                                            # no-op
    with pytest.raises(GrabsError, match="back to 3 entries .* at 35 or 20"):
        buf.rollback(3)
    if reopen:                                                         # killed between flush and checkpoint
        _drop(buf)
        buf = PseudoMaskBuffer(root)
    real = buf._undo
    monkeypatch.setattr(buf, "_undo", lambda arrays: (_ for _ in ()).throw(KeyboardInterrupt("killed")))
    with pytest.raises(KeyboardInterrupt):                             # a kill inside the rollback ...
        buf.rollback(total)
    monkeypatch.undo()
    _drop(buf)
    buf = PseudoMaskBuffer(root)                                       # ... is finished on open
    assert real is not None and buf.total == total and len(buf) == 20
    _same_entries(_entries(buf), before[0])
    _same_store(_store(root), before[1])
    assert buf.scene_ids() == before[2] and buf.n_masks() == before[3] and not list(root.glob("flush-*.npz"))
    with pytest.raises(GrabsError, match="only the last flush"):       # one level of undo
        buf.rollback(0)
    _random_adds(buf, rng, 5, iteration=2)
    buf.flush()
    assert buf.total == 25 and _entries(buf)["iteration"][-5:].tolist() == [2] * 5


def test_more_adds_than_capacity_in_one_flush(tmp_path):
    buf = PseudoMaskBuffer(tmp_path / "pm", capacity=4, max_scene_points=512)
    for i in range(6):
        buf.add("room_a", 300, np.arange(40 * i, 40 * i + 30), 9.0, i)
    buf.flush()
    assert len(buf) == 4 and buf.total == 6 and buf.n_masks() == 6
    assert _entries(buf)["iteration"].tolist() == [2, 3, 4, 5]
    buf.rollback(0)
    assert len(buf) == 0 and buf.n_masks() == 0 and _store(tmp_path / "pm") == {}


# A writer that kills itself with SIGKILL just before its `kill_before`-th file write (journal,
# commit record, storage length, scene files, phase record: every write the buffer makes goes
# through these two functions), so each run crashes at a known point of a flush or of a recovery.
# It runs in a child of a fork server that imported the buffer module once (a plain fork of the
# test process could inherit a lock held by one of its threads and hang); it appends the entry
# count of every flush that returned to `log`.
def _writer_that_kills_itself(root, kill_before, log):
    import src.masks.buffer as mb

    writes = [0]

    def counted(write):
        def wrapper(*args, **kwargs):
            writes[0] += 1
            if writes[0] == kill_before:
                os.kill(os.getpid(), signal.SIGKILL)
            return write(*args, **kwargs)
        return wrapper

    mb.save_npz, mb.write_json = counted(mb.save_npz), counted(mb.write_json)
    buf = mb.PseudoMaskBuffer(root, capacity=100000, max_scene_points=4096)
    i = buf._state["total"]
    while True:
        for _ in range(7):
            r = np.random.default_rng(i)
            n = 1000 + 500 * (i % 3)
            start = r.integers(0, n - 300)
            buf.add(f"scene_{i % 3}", n, np.arange(start, start + r.integers(20, 300)), 9 + r.random(), i)
            i += 1
        buf.flush()
        with open(log, "a") as fh:
            fh.write(f"{i}\n")


def test_killed_process_reopens_consistent(tmp_path):
    import multiprocessing

    root, log = tmp_path / "pm", tmp_path / "flushed.txt"
    fork = multiprocessing.get_context("forkserver")
    fork.set_forkserver_preload(["src.masks.buffer", __name__])
    flushed = 0
    for kill_before in range(12, 20):      # one run per point: each write of a flush (and of a recovery)
        log.write_text("")
        proc = fork.Process(target=_writer_that_kills_itself, args=(root, kill_before, log))
        proc.start()
        proc.join(120)
        assert proc.exitcode == -signal.SIGKILL
        printed = [int(line) for line in log.read_text().split()]
        flushed = printed[-1] if printed else flushed           # entries of the last flush that returned
        buf = PseudoMaskBuffer(root)
        e = _entries(buf)
        n = len(buf)
        assert n % 7 == 0 and n >= flushed and buf._state["total"] == n
        assert e["iteration"].tolist() == list(range(n))
        _same_store(_store(root), _replay(e, buf.scene_ids()))
        buf.close()
        flushed = n


def test_errors(tmp_path):
    root = tmp_path / "pm"
    buf = PseudoMaskBuffer(root, capacity=10, max_scene_points=256)
    with pytest.raises(GrabsError, match="room_big: 300 points exceed max_scene_points=256"):
        buf.add("room_big", 300, np.arange(5), 9.0, 0)
    with pytest.raises(GrabsError, match="outside"):
        buf.add("room_a", 100, np.array([100]), 9.0, 0)
    with pytest.raises(GrabsError, match="cannot name a file"):
        buf.add("../x", 100, np.arange(5), 9.0, 0)
    with pytest.raises(GrabsError, match="another process"):
        PseudoMaskBuffer(root)
    buf.add("room_a", 100, np.arange(5), 9.0, 0)
    buf.close()
    with pytest.raises(GrabsError, match="capacity is 10, asked for 20"):
        PseudoMaskBuffer(root, capacity=20)
    (root / "stream" / "meta.json").write_text("{")
    with pytest.raises(GrabsError, match="stream: corrupt replay-buffer storage"):
        PseudoMaskBuffer(root)
    meta = json.loads((root / "buffer.json").read_text())
    last = {"seq": 9, "len": 0, "cursor": 0, "start": 0, "total": 0, "n_scenes": 0, "phase": "apply"}
    (root / "buffer.json").write_text(json.dumps(dict(meta, last=last)))
    with pytest.raises(GrabsError, match="flush-9.npz: corrupt or missing flush journal"):
        PseudoMaskBuffer(root)
    (root / "buffer.json").write_text('{"format": "grabs-mask-buffer", "version"')
    with pytest.raises(GrabsError, match="buffer.json: corrupt buffer record"):
        PseudoMaskBuffer(root)
    with pytest.raises(GrabsError, match="buffer.json: missing"):
        PseudoMaskBuffer.open(tmp_path / "nothing")
    open_folder(tmp_path / "plain", create=True)       # merged masks written by something else
    save_npz(tmp_path / "plain" / "scenes" / "s.npz", bits=np.packbits(np.ones((1, 10), bool), axis=1),
             n_points=np.int64(10), scores=np.ones(1, np.float32), version=np.int64(0))
    with pytest.raises(GrabsError, match="no buffer.json"):
        PseudoMaskBuffer(tmp_path / "plain")
