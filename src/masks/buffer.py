"""The RL stage's pseudo-mask replay buffer: a torchrl stream of every positive plus the merged store.

`PseudoMaskBuffer(root)` owns one folder (the RL run's `pseudo_masks/`), format version 1:

    format.json, scenes/<id>.npz   the merged masks (format: `src/masks/store.py`), what training
                                   reads through `PseudoMaskStore` (`seg.pseudo_masks=<root>`, also while RL runs)
    buffer.json                    the commit record, replaced atomically: format, version, capacity,
                                   max_scene_points, seq (flushes), len, cursor, total (entries ever flushed),
                                   scene_ids (stream scene index -> id), last (the last flush: its state before,
                                   phase "apply" | "done" | "undo"; null when none can be undone)
    flush-<seq>.npz                the last flush's journal: its new stream entries and scene files (redo), and
                                   the slots and scene files it overwrote (undo)
    stream/                        a torchrl `LazyMemmapStorage(capacity)` kept in place, one slot per positive:
        scene (int64, index into scene_ids), bits (uint8 [ceil(max_scene_points / 8)], np.packbits of the mask
        padded to max_scene_points), n_points (int64), score (float32, 10 - Chamfer), iteration (int64);
        <key>.memmap + meta.json (tensordict) + storage_metadata.json (torchrl). Reload it by hand with
        `s = LazyMemmapStorage(capacity, scratch_dir=root/"stream"); s.loads(root/"stream")` (zero-copy).
    .lock                          flock of the one writer (src/core/folder_lock.py)

Semantics. `add` merges into an in-memory copy of the scene (`merge_mask` with the buffer's thresholds: IoU >= 0.5
keeps the higher score, > 80% containment drops the smaller) and queues the entry; nothing reaches the disk until
`flush`: journal, then buffer.json (the commit point), then the stream slots (fsynced) and the scene files,
then phase "done". Opening re-applies a committed flush left half done, so after a kill at any moment the
buffer and store equal those of the last committed flush: later adds are lost from both, nothing flushed is
lost or doubled. `rollback(total)` undoes the last flush (a kill between `flush()` and the checkpoint that
records `total`). A reader of the store sees each scene file whole, old or new. A full stream wraps (oldest
slots overwritten, round robin); the store keeps every merged mask. A flush costs time and disk in
proportion to the entries since the last one: the storage files are sparse and written in place (torchrl's
`dumps` to another folder would copy the whole capacity every time).
"""
from __future__ import annotations

import json
import logging
import os
import shutil
from pathlib import Path

import numpy as np
import torch
from tensordict import TensorDict
from torchrl.data import LazyMemmapStorage, ReplayBuffer

from src.core.atomic import atomic_path, remove_temporaries, save_npz, write_json
from src.core.errors import GrabsError
from src.core.folder_lock import FolderLock
from src.masks.store import (PseudoMaskStore, check_thresholds, merge_mask, open_folder, read_scene, scene_path,
                                   stored_scene_ids, unpack)

BUFFER_FORMAT, BUFFER_VERSION = "grabs-mask-buffer", 1
DEFAULT_CAPACITY, DEFAULT_MAX_POINTS = 100_000, 262_144
FIELDS = ("scene", "bits", "n_points", "score", "iteration")


class _QuietInit(logging.Filter):
    def filter(self, record: logging.LogRecord) -> bool:
        return not record.getMessage().startswith("Initialized LazyMemmapStorage")


logging.getLogger("torchrl").addFilter(_QuietInit())


class PseudoMaskBuffer:
    """Open (resume) or create the buffer folder `root`; capacity / max_scene_points default to the stored ones;
    `merge_iou` / `containment` are the merge thresholds (`rl.masks`)."""

    def __init__(self, root: str | Path, capacity: int | None = None, max_scene_points: int | None = None,
                 merge_iou: float = 0.5, containment: float = 0.8):
        self.root = Path(root)
        self._merge = check_thresholds(merge_iou, containment)
        self._lock = FolderLock(self.root, "pseudo-mask buffer")
        try:
            self._load(capacity, max_scene_points)
        except BaseException:
            self._lock.release()
            raise

    def _load(self, capacity: int | None, max_scene_points: int | None) -> None:
        open_folder(self.root, create=True)
        self._meta, self._stream = self.root / "buffer.json", self.root / "stream"
        for folder in (self.root, self._stream, self.root / "scenes"):
            remove_temporaries(folder)                          # of a killed writer
        if self._meta.exists():
            self._state = self._read_state()
            for key, want in (("capacity", capacity), ("max_scene_points", max_scene_points)):
                if want is not None and want != self._state[key]:
                    raise GrabsError(f"{self._meta}: {key} is {self._state[key]}, asked for {want}")
        else:
            if stored_scene_ids(self.root):
                raise GrabsError(f"{self.root}: holds pseudo masks but no buffer.json (not a PseudoMaskBuffer folder)")
            self._state = {"format": BUFFER_FORMAT, "version": BUFFER_VERSION, "capacity": int(capacity or DEFAULT_CAPACITY),
                           "max_scene_points": int(max_scene_points or DEFAULT_MAX_POINTS), "seq": 0, "len": 0,
                           "cursor": 0, "total": 0, "scene_ids": [], "last": None}
            write_json(self._meta, self._state)
        self.capacity, self.max_scene_points = self._state["capacity"], self._state["max_scene_points"]
        last = self._state["last"]
        if last and last["phase"] == "apply":                  # killed inside a committed flush: finish it
            self._open_stream(last["len"])
            self._redo(self._read_journal(), self._state)
            self._set_phase("done")
        elif last and last["phase"] == "undo":                 # killed inside a rollback: finish it
            self._open_stream(self._state["len"])
            self._undo(self._read_journal())
        else:
            self._open_stream(self._state["len"])
        keep = f"flush-{last['seq']}.npz" if self._state["last"] else None
        for old in self.root.glob("flush-*.npz"):
            if old.name != keep:
                old.unlink()
        self._reset_memory()

    def _reset_memory(self) -> None:
        self._scene_index = {s: i for i, s in enumerate(self._state["scene_ids"])}
        self._pending: list[tuple] = []
        self._work: dict[str, list] = {}                        # scene -> [masks, scores, hits, version, dirty]
        self._counts = {s: len(read_scene(scene_path(self.root, s))[1]) for s in stored_scene_ids(self.root)}

    @classmethod
    def open(cls, root: str | Path) -> "PseudoMaskBuffer":
        """Reopen an existing buffer (GrabsError if `root` holds none)."""
        if not (Path(root) / "buffer.json").is_file():
            raise GrabsError(f"{Path(root) / 'buffer.json'}: missing; not a pseudo-mask buffer")
        return cls(root)

    # ---- files ------------------------------------------------------------------------------------------
    def _read_state(self) -> dict:
        try:
            state = json.loads(self._meta.read_text())
        except (OSError, ValueError) as exc:
            raise GrabsError(f"{self._meta}: corrupt buffer record ({type(exc).__name__}: {exc})") from None
        problem = None
        if not isinstance(state, dict) or state.get("format") != BUFFER_FORMAT or state.get("version") != BUFFER_VERSION:
            problem = "wrong format or version"
        elif not all(isinstance(state.get(k), int) for k in ("capacity", "max_scene_points", "seq", "len", "cursor", "total")):
            problem = "counters missing or not integers"
        elif not isinstance(state.get("scene_ids"), list) or "last" not in state:
            problem = "scene_ids or last missing"
        if problem:
            raise GrabsError(f"{self._meta}: corrupt buffer record ({problem})")
        return state

    def _read_journal(self) -> dict:
        path = self.root / f"flush-{self._state['last']['seq']}.npz"
        try:
            with np.load(path, allow_pickle=False) as f:
                return {k: f[k] for k in f.files}
        except Exception as exc:
            raise GrabsError(f"{path}: corrupt or missing flush journal ({type(exc).__name__}: {exc})") from None

    def _open_stream(self, length: int) -> None:
        """The torchrl buffer over stream/, holding its first `length` slots (in place)."""
        if length == 0 and self._stream.exists():
            shutil.rmtree(self._stream)                         # nothing committed: start the files afresh
        self._rb = ReplayBuffer(storage=LazyMemmapStorage(self.capacity, scratch_dir=self._stream))
        if length:
            self._write_storage_len(length)
            try:
                self._rb.storage.loads(self._stream)
                width = self._rb.storage.get(torch.tensor([0]))["bits"].shape[-1]
            except Exception as exc:
                raise GrabsError(f"{self._stream}: corrupt replay-buffer storage ({type(exc).__name__}: {exc})") from None
            if width != self._nbytes or len(self._rb) != length:
                raise GrabsError(f"{self._stream}: replay-buffer storage holds {len(self._rb)} entries of {width} bytes, "
                                 f"{self._meta} says {length} of {self._nbytes}")
        # the write position is the record's `cursor`; slots are written by index (`_redo`), never by the writer

    def _write_storage_len(self, length: int) -> None:
        # torchrl's TensorStorageCheckpointer metadata, written atomically (its own dumps writes it in place)
        write_json(self._stream / "storage_metadata.json", {"metadata": {}, "is_pytree": False, "len": int(length)})

    def _sync_stream(self) -> None:
        for path in self._stream.glob("*.memmap"):
            fd = os.open(path, os.O_RDONLY)
            try:
                os.fsync(fd)
            finally:
                os.close(fd)

    def _set_phase(self, phase: str) -> None:
        self._state = dict(self._state, last=dict(self._state["last"], phase=phase))
        write_json(self._meta, self._state)

    @property
    def _nbytes(self) -> int:
        return (self.max_scene_points + 7) // 8

    # ---- adding -----------------------------------------------------------------------------------------
    def _scene(self, scene_id: str, n_points: int) -> list:
        if scene_id not in self._work:
            path = scene_path(self.root, scene_id)             # also rejects ids that cannot name a file
            bits, scores, hits, stored_n, version = read_scene(path)
            masks = unpack(bits, stored_n) if len(scores) else np.zeros((0, n_points), dtype=bool)
            self._work[scene_id] = [masks, scores, hits, version, False]
        work = self._work[scene_id]
        if work[0].shape[1] != n_points:
            raise GrabsError(f"scene {scene_id}: stored masks cover {work[0].shape[1]} points, the new one {n_points}")
        return work

    def add(self, scene_id: str, n_points: int, indices: np.ndarray, score: float, iteration: int) -> bool:
        """Queue one positive (scene point indices, score = 10 - Chamfer); True if the merged store keeps it."""
        n_points = int(n_points)
        if n_points > self.max_scene_points:
            raise GrabsError(f"scene {scene_id}: {n_points} points exceed max_scene_points={self.max_scene_points} "
                             f"of the pseudo-mask buffer {self.root}")
        idx = np.asarray(indices).ravel()
        idx = np.flatnonzero(idx) if idx.dtype == bool else idx.astype(np.int64)
        if idx.size and (idx.min() < 0 or idx.max() >= n_points):
            raise GrabsError(f"scene {scene_id}: mask indices outside [0, {n_points})")
        work = self._scene(scene_id, n_points)
        score = float(np.float32(score))                        # as the stream stores it: replays merge alike
        full = np.zeros(self.max_scene_points, dtype=bool)
        full[idx] = True
        masks, scores, hits, kept = merge_mask(work[0], work[1], work[2], full[:n_points], score, *self._merge)
        if kept or not np.array_equal(hits, work[2]):           # a new mask, or a hit on a stored one
            work[0], work[1], work[2], work[4] = masks, scores, hits, True
            self._counts[scene_id] = len(scores)
        self._scene_index.setdefault(scene_id, len(self._scene_index))
        self._pending.append((self._scene_index[scene_id], np.packbits(full), n_points, score, int(iteration)))
        return kept

    # ---- flush, redo, undo ------------------------------------------------------------------------------
    def flush(self) -> None:
        """Persist every add so far (stream + store); a kill inside leaves the previous or this flush, whole."""
        if not self._pending:
            return
        s, n, cap = self._state, len(self._pending), self.capacity
        rows = self._pending[-cap:]                             # more than a whole stream at once: the last ones
        start = (s["cursor"] + n - len(rows)) % cap
        arrays = {"scene": np.array([r[0] for r in rows], np.int64), "bits": np.stack([r[1] for r in rows]),
                  "n_points": np.array([r[2] for r in rows], np.int64),
                  "score": np.array([r[3] for r in rows], np.float32),
                  "iteration": np.array([r[4] for r in rows], np.int64)}
        slots = (start + np.arange(len(rows))) % cap
        slots = slots[slots < s["len"]]                         # wrapping: keep what it overwrites, for undo
        arrays["u_slots"] = slots
        old = self._rb.storage.get(torch.from_numpy(slots)) if len(slots) else None
        for k in FIELDS:
            arrays[f"u_{k}"] = old[k].numpy() if old is not None else arrays[k][:0]
        dirty = sorted(sid for sid, w in self._work.items() if w[4])
        arrays["scene_files"] = np.array(dirty, dtype=str)
        for j, sid in enumerate(dirty):
            masks, scores, hits, version, _ = self._work[sid]
            arrays[f"f{j}_bits"], arrays[f"f{j}_scores"] = np.packbits(masks, axis=1), scores.astype(np.float32)
            arrays[f"f{j}_hits"] = hits.astype(np.int32)
            arrays[f"f{j}_n"], arrays[f"f{j}_version"] = np.int64(masks.shape[1]), np.int64(version + 1)
            path = self.root / "scenes" / f"{sid}.npz"
            arrays[f"u{j}_file"] = np.frombuffer(path.read_bytes() if path.exists() else b"", np.uint8)
        save_npz(self.root / f"flush-{s['seq'] + 1}.npz", **arrays)
        last = {"seq": s["seq"] + 1, "len": s["len"], "cursor": s["cursor"], "start": start, "total": s["total"],
                "n_scenes": len(s["scene_ids"]), "phase": "apply"}
        new = dict(s, seq=s["seq"] + 1, len=min(s["len"] + n, cap), cursor=(s["cursor"] + n) % cap,
                   total=s["total"] + n, scene_ids=list(self._scene_index), last=last)
        write_json(self._meta, new)                             # the commit point
        self._state = new
        self._redo(arrays, self._state)
        self._set_phase("done")
        (self.root / f"flush-{s['seq']}.npz").unlink(missing_ok=True)
        self._pending, self._work = [], {}

    def _redo(self, arrays: dict, state: dict) -> None:
        """Write a committed flush's entries and scene files (idempotent from the flush's start state)."""
        n = len(arrays["scene"])
        slots = torch.from_numpy((state["last"]["start"] + np.arange(n)) % self.capacity)
        self._rb.storage.set(slots, TensorDict({k: torch.from_numpy(np.ascontiguousarray(arrays[k])) for k in FIELDS},
                                               batch_size=[n]))
        if len(self._rb) != state["len"]:
            raise GrabsError(f"{self._stream}: stream length {len(self._rb)} disagrees with {self._meta} ({state['len']})")
        self._sync_stream()
        self._write_storage_len(state["len"])
        for j, sid in enumerate(arrays["scene_files"].tolist()):
            hits = arrays.get(f"f{j}_hits", np.ones(len(arrays[f"f{j}_scores"]), np.int32))   # journals before hits
            save_npz(self.root / "scenes" / f"{sid}.npz", bits=arrays[f"f{j}_bits"], n_points=arrays[f"f{j}_n"],
                     scores=arrays[f"f{j}_scores"], hits=hits, version=arrays[f"f{j}_version"])

    def _undo(self, arrays: dict) -> None:
        """Put back what the last flush overwrote and return to the state before it (idempotent)."""
        last = self._state["last"]
        if len(arrays["u_slots"]):
            self._rb.storage.set(torch.from_numpy(arrays["u_slots"]), TensorDict(
                {k: torch.from_numpy(arrays[f"u_{k}"]) for k in FIELDS}, batch_size=[len(arrays["u_slots"])]),
                set_cursor=False)
            self._sync_stream()
        for j, sid in enumerate(arrays["scene_files"].tolist()):
            path, before = self.root / "scenes" / f"{sid}.npz", arrays[f"u{j}_file"].tobytes()
            if before:
                with atomic_path(path, suffix=".npz") as tmp:
                    tmp.write_bytes(before)
            else:
                path.unlink(missing_ok=True)
        self._state = dict(self._state, seq=last["seq"] - 1, len=last["len"], cursor=last["cursor"],
                           total=last["total"], scene_ids=self._state["scene_ids"][:last["n_scenes"]], last=None)
        write_json(self._meta, self._state)
        self._open_stream(self._state["len"])
        (self.root / f"flush-{last['seq']}.npz").unlink(missing_ok=True)

    def rollback(self, total: int) -> None:
        """Return to the flush after which `total` entries had been flushed: this one or the one before it."""
        self._pending, self._work = [], {}
        last = self._state["last"]
        if total != self._state["total"]:
            if not last or total != last["total"]:
                can = f"{self._state['total']}" + (f" or {last['total']}" if last else "")
                raise GrabsError(f"{self.root}: cannot roll the pseudo-mask buffer back to {total} entries "
                                 f"(it can be at {can}: only the last flush can be undone)")
            arrays = self._read_journal()
            self._set_phase("undo")
            self._undo(arrays)
        self._reset_memory()

    def close(self) -> None:
        """Flush, then release the folder."""
        self.flush()
        self._lock.release()

    def __enter__(self) -> "PseudoMaskBuffer":
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    # ---- queries ----------------------------------------------------------------------------------------
    def reader(self, min_hits: int = 1) -> PseudoMaskStore:
        """The merged masks as training reads them (flushed ones only, found at least `min_hits` times)."""
        return PseudoMaskStore(self.root, min_hits)

    @property
    def total(self) -> int:
        """Entries ever flushed (what a checkpoint records for `rollback`)."""
        return self._state["total"]

    def __len__(self) -> int:
        """Entries in the stream, unflushed adds included (at most `capacity`)."""
        return min(self._state["len"] + len(self._pending), self.capacity)

    def n_masks(self) -> int:
        """Masks in the merged view, unflushed adds included."""
        return sum(self._counts.values())

    def scene_ids(self) -> list[str]:
        """Scenes with at least one stream entry, in stream-index order."""
        return list(self._scene_index)

    def entries(self) -> TensorDict:
        """The flushed stream, oldest first (a copy)."""
        n, cap = self._state["len"], self.capacity
        if n == 0:
            return TensorDict({}, batch_size=[0])
        order = torch.arange(n) if n < cap else (torch.arange(cap) + self._state["cursor"]) % cap
        return self._rb.storage.get(order).clone()

    def sample(self, batch_size: int) -> TensorDict:
        """A uniform sample (with replacement) of flushed entries; `np.unpackbits(bits, count=n_points)` gives a mask."""
        if self._state["len"] == 0:
            raise GrabsError(f"{self.root}: the pseudo-mask stream is empty (nothing flushed yet)")
        return self._rb.sample(batch_size)
