"""The priors service shared by collector workers: requests batched into one network pass, the
verdicts of each worker's own service (in threads here; over RPC in tests/rl/test_rl_workers.py)."""
import threading

import numpy as np
import pytest

from priors.shared_service import BatchingScorer
from priors.verdict_cache import VerdictCache
from tests.priors.test_service import _batch, _plane, _service, _sphere


def _requests():
    rng = np.random.default_rng(1)
    a = _batch([_sphere(rng, 400), _plane(rng, 400)])
    b = _batch([_plane(rng, 380), _sphere(rng, 300, r=0.25), _sphere(rng, 350)])
    return [dict(points=a[0], valid=a[1], scene_id="s0", states=np.arange(6.0).reshape(2, 3)),
            dict(points=b[0], valid=b[1], scene_id="s1", states=np.arange(9.0).reshape(3, 3))]


def _assert_same(x, y):
    for a, b in zip((x.positive, x.chamfer, x.mask, x.score, x.typicality),
                    (y.positive, y.chamfer, y.mask, y.score, y.typicality)):
        np.testing.assert_array_equal(a, b)


def test_score_many_equals_one_call_per_request_with_and_without_cache():
    requests = _requests()
    alone = [_service().score(**r) for r in requests]
    for cache in (None, VerdictCache(max_entries=100)):
        service = _service(cache=cache)
        for _ in range(2):                          # the second round is answered from the cache
            for got, want in zip(service.score_many(requests), alone):
                _assert_same(got, want)
    verdicts = np.concatenate([s.positive for s in alone])
    assert verdicts.any() and not verdicts.all()          # both kinds of answer are compared


def test_concurrent_requests_are_scored_in_one_batch():
    requests = _requests()
    service = _service()
    alone = [service.score(**r) for r in requests]
    scorer = BatchingScorer(service, clients=2, max_wait=30.0)     # waits for both clients
    results = [None, None]

    def client(i):
        results[i] = scorer.score(**requests[i])

    threads = [threading.Thread(target=client, args=(i,)) for i in range(2)]
    for t in threads:
        t.start()
    for t in threads:
        t.join(60)
    assert scorer.calls == 1 and scorer.requests == 2
    for got, want in zip(results, alone):
        _assert_same(got, want)
    lone = BatchingScorer(service, clients=2, max_wait=0.01).score(**requests[0])   # a lone request waits briefly
    _assert_same(lone, alone[0])


def test_an_error_reaches_every_waiting_caller():
    scorer = BatchingScorer(_service(), clients=1)
    with pytest.raises(ValueError, match="points must be"):
        scorer.score(points=np.zeros((2, 5)), valid=np.zeros((2, 5), bool))
