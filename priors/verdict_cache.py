"""A bounded LRU memo of prior verdicts keyed by (scene id, quantised container state).

Container actions move on a lattice: centre steps of Δs = 0.3 m, radius ×0.75 / ÷0.75, so the
same cylinder recurs across steps, agents and PPO epochs, but reached by different float paths
(0.1 + 0.3 + 0.3 - 0.3 != 0.4 in binary). Keys therefore quantise the state: centre x, y to
multiples of `position_quantum` (metres) and log(radius) to multiples of `log_radius_quantum`
(a relative step, since the radius moves by ratios). The quanta must lie far above float drift
(~1e-15) and far below the action steps (0.3 m, |log 0.75| = 0.29): then two lattice states
either share a key or are many quanta apart, so a key never merges two different containers.

Why no library: `functools.lru_cache` memoises a function and exposes neither per-key `put`
nor `get` without computing, and cachetools would be a dependency for ~40 lines of
`collections.OrderedDict` (move_to_end / popitem(last=False) are exactly LRU).

The cache stores and returns the very object it was given (no copy): treat verdicts as
immutable. It is only correct when a verdict is a deterministic function of (scene, state) and
the frozen prior; seed any sampling (DDIM, point subsampling) from the key, and `clear()` when
the prior or the thresholds change. Not thread-safe (one per environment worker).
"""
from __future__ import annotations

import dataclasses
import math
import sys
from collections import OrderedDict
from typing import Any, Callable, Hashable, Sequence

import numpy as np

Key = tuple  # (scene_id, qx, qy, qlog_r)


def estimate_bytes(obj: Any, depth: int = 3) -> int:
    """Rough size of a verdict: numpy buffers by nbytes, containers / dataclasses by their fields."""
    if isinstance(obj, np.ndarray):
        return int(obj.nbytes) + 112
    size = sys.getsizeof(obj)
    if depth <= 0:
        return size
    if dataclasses.is_dataclass(obj) and not isinstance(obj, type):
        return size + sum(estimate_bytes(getattr(obj, f.name), depth - 1) for f in dataclasses.fields(obj))
    if isinstance(obj, dict):
        return size + sum(estimate_bytes(k, depth - 1) + estimate_bytes(v, depth - 1) for k, v in obj.items())
    if isinstance(obj, (list, tuple, set, frozenset)):
        return size + sum(estimate_bytes(v, depth - 1) for v in obj)
    return size


class VerdictCache:
    """LRU map (scene id, container state (cx, cy, r)) -> verdict, bounded by entries and bytes.

    max_entries: most entries kept; max_bytes: optional bound on the summed `sizeof` estimates
    (the newest entry is always kept, even alone over the bound). Counters: hits, misses, puts,
    evictions; `stats()` returns them with the current size.
    """

    def __init__(self, max_entries: int = 100_000, position_quantum: float = 1e-4,
                 log_radius_quantum: float = 1e-4, max_bytes: int | None = None,
                 sizeof: Callable[[Any], int] = estimate_bytes):
        if max_entries < 1:
            raise ValueError(f"max_entries must be >= 1, got {max_entries}")
        if not (position_quantum > 0 and log_radius_quantum > 0):
            raise ValueError("quanta must be positive")
        self.max_entries, self.max_bytes, self.sizeof = int(max_entries), max_bytes, sizeof
        self.position_quantum, self.log_radius_quantum = float(position_quantum), float(log_radius_quantum)
        self._data: OrderedDict[Key, tuple[Any, int]] = OrderedDict()  # key -> (verdict, bytes)
        self.bytes = 0
        self.hits = self.misses = self.puts = self.evictions = 0

    def key(self, scene_id: Hashable, state: Sequence[float]) -> Key:
        """(scene_id, (cx, cy, r)) -> (scene_id, round(cx/q), round(cy/q), round(log r / q_log))."""
        cx, cy, r = (float(v) for v in state)
        if not (math.isfinite(cx) and math.isfinite(cy) and math.isfinite(r) and r > 0):
            raise ValueError(f"container state must be finite with radius > 0, got {tuple(state)}")
        # round() is half-to-even on exact ties; lattice states sit far from ties (see module doc)
        return (scene_id, round(cx / self.position_quantum), round(cy / self.position_quantum),
                round(math.log(r) / self.log_radius_quantum))

    def get(self, scene_id: Hashable, state: Sequence[float], default: Any = None) -> Any:
        """The cached verdict (marked most recently used) or `default`; counts a hit or a miss."""
        k = self.key(scene_id, state)
        item = self._data.get(k)
        if item is None:
            self.misses += 1
            return default
        self._data.move_to_end(k)
        self.hits += 1
        return item[0]

    def put(self, scene_id: Hashable, state: Sequence[float], verdict: Any) -> None:
        """Store (or replace) a verdict as most recently used; evict least recently used entries."""
        k = self.key(scene_id, state)
        size = int(self.sizeof(verdict))
        old = self._data.pop(k, None)
        if old is not None:
            self.bytes -= old[1]
        self._data[k] = (verdict, size)
        self.bytes += size
        self.puts += 1
        while len(self._data) > 1 and (len(self._data) > self.max_entries
                                       or (self.max_bytes is not None and self.bytes > self.max_bytes)):
            _, (_, freed) = self._data.popitem(last=False)
            self.bytes -= freed
            self.evictions += 1

    def __contains__(self, scene_state: tuple[Hashable, Sequence[float]]) -> bool:
        """(scene_id, state) in cache; no counters, no recency change."""
        return self.key(*scene_state) in self._data

    def __len__(self) -> int:
        return len(self._data)

    def clear(self) -> None:
        """Drop every entry and reset the counters."""
        self._data.clear()
        self.bytes = 0
        self.hits = self.misses = self.puts = self.evictions = 0

    def stats(self) -> dict:
        lookups = self.hits + self.misses
        return {"entries": len(self._data), "max_entries": self.max_entries, "bytes": self.bytes,
                "max_bytes": self.max_bytes, "hits": self.hits, "misses": self.misses, "puts": self.puts,
                "evictions": self.evictions, "hit_rate": self.hits / lookups if lookups else 0.0}
