import numpy as np
import pytest

from priors.objectness import Verdict
from priors.verdict_cache import VerdictCache, estimate_bytes


def test_states_reached_by_different_float_paths_share_a_key():
    cache = VerdictCache()
    x_path = 0.1 + 0.3 + 0.3 - 0.3
    r_path = 1.5 * 0.75 / 0.75
    y_path = -0.2
    for _ in range(5):  # a long walk: 5 round trips of +x / -x and shrink / grow
        y_path = (y_path + 0.3) - 0.3
        r_path = (r_path * 0.75) / 0.75
    assert x_path != 0.4  # the drift the quantisation must absorb
    cache.put("scene0", (0.4, -0.2, 1.5), "verdict")
    assert cache.get("scene0", (x_path, y_path, r_path)) == "verdict"
    assert cache.key("scene0", (x_path, y_path, r_path)) == cache.key("scene0", (0.4, -0.2, 1.5))


def test_distinct_lattice_states_and_scenes_miss():
    cache = VerdictCache()
    cache.put("s", (0.4, 0.0, 1.5), 1)
    for scene, state in [("s", (0.7, 0.0, 1.5)), ("s", (0.4, 0.3, 1.5)), ("s", (0.4, 0.0, 1.5 * 0.75)),
                         ("s", (0.4, 0.0, 1.5 / 0.75)), ("t", (0.4, 0.0, 1.5)), ("s", (0.4 + 2e-4, 0.0, 1.5))]:
        assert cache.get(scene, state, default="miss") == "miss"
    assert cache.hits == 0 and cache.misses == 6


def test_lru_eviction_order_and_counters():
    cache = VerdictCache(max_entries=3)
    for i in range(3):
        cache.put("s", (0.3 * i, 0.0, 1.0), i)
    assert cache.get("s", (0.0, 0.0, 1.0)) == 0          # state 0 becomes most recent
    cache.put("s", (0.9, 0.0, 1.0), 3)                   # evicts state 1, the least recent
    assert ("s", (0.3, 0.0, 1.0)) not in cache
    assert [("s", (0.3 * i, 0.0, 1.0)) in cache for i in (0, 2, 3)] == [True, True, True]
    cache.put("s", (0.6, 0.0, 1.0), 22)                  # replacing refreshes, never evicts
    cache.put("s", (1.2, 0.0, 1.0), 4)                   # evicts state 0 now
    assert ("s", (0.0, 0.0, 1.0)) not in cache and cache.get("s", (0.6, 0.0, 1.0)) == 22
    assert cache.get("s", (0.3, 0.0, 1.0)) is None
    st = cache.stats()
    assert (st["entries"], st["hits"], st["misses"], st["puts"], st["evictions"]) == (3, 2, 1, 6, 2)
    assert st["hit_rate"] == pytest.approx(2 / 3)
    cache.clear()
    assert len(cache) == 0 and cache.stats()["hits"] == 0 and cache.bytes == 0


def test_get_returns_exactly_what_was_put():
    cache = VerdictCache(max_entries=8)
    fresh = [Verdict(bool(i % 2), float(i), np.arange(i) % 2 == 0, 10.0 - i) for i in range(4)]
    for i, verdict in enumerate(fresh):                   # look up, then store the miss (PriorService.score_many)
        assert cache.get("s", (0.3 * i, 0.0, 1.5)) is None
        cache.put("s", (0.3 * i, 0.0, 1.5), verdict)
    again = [cache.get("s", (0.3 * i + 1e-13, 0.0, 1.5 * 0.75 / 0.75)) for i in range(4)]
    for f, a in zip(fresh, again):
        assert a is f                                     # the stored object itself
        assert (a.positive, a.chamfer, a.score) == (f.positive, f.chamfer, f.score)
        np.testing.assert_array_equal(a.mask, f.mask)
    assert cache.hits == 4 and cache.misses == 4 and cache.evictions == 0
    missing = object()
    cache.put("s", (5.0, 5.0, 0.5), None)
    assert cache.get("s", (5.0, 5.0, 0.5), missing) is None and ("s", (5.0, 5.0, 0.5)) in cache  # None is a value


def test_byte_bound_evicts_and_keeps_newest():
    item = np.zeros(1000, dtype=np.float64)               # ~8 kB each
    cache = VerdictCache(max_entries=100, max_bytes=3 * estimate_bytes(item))
    for i in range(5):
        cache.put("s", (0.3 * i, 0.0, 1.0), item.copy())
    assert len(cache) == 3 and cache.evictions == 2 and cache.bytes <= cache.max_bytes
    cache.put("s", (9.0, 0.0, 1.0), np.zeros(100_000))    # alone over the bound: kept, others go
    assert len(cache) == 1 and ("s", (9.0, 0.0, 1.0)) in cache


def test_invalid_states_are_clear_errors():
    cache = VerdictCache()
    for state in [(0.0, 0.0, 0.0), (0.0, 0.0, -1.0), (float("nan"), 0.0, 1.0), (0.0, float("inf"), 1.0)]:
        with pytest.raises(ValueError):
            cache.get("s", state)
    with pytest.raises(ValueError):
        VerdictCache(max_entries=0)
