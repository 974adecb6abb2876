"""One priors service for many collector workers, over torch.distributed.rpc (`rl.collector.priors=shared`).

The trainer's process holds the frozen prior (on `device`, e.g. its GPU) and serves it as the RPC
worker "priors" (rank 0); each collector worker joins as "collector<w>" (rank w + 1) and scores
through `RemotePriors`, which has the service's one interface, `score(...)`. On the server,
`BatchingScorer` gathers the requests that arrive together (until one from every client is in,
or `max_wait` seconds after the first) and scores them in one `score_many` call, so N workers
cost one network pass per step instead of N. A container's verdict never depends on the
containers batched with it, so the verdicts are those of a worker's own service.
"""
from __future__ import annotations

import atexit
import threading
import time

import torch.distributed.rpc as rpc

SERVER_NAME = "priors"
_SCORER = None            # the server process's BatchingScorer, read by the RPC handler below


class BatchingScorer:
    """Thread-safe `score`: concurrent calls are scored together in one `service.score_many`."""

    def __init__(self, service, clients: int, max_wait: float = 0.02):
        self.service, self.clients, self.max_wait = service, int(clients), float(max_wait)
        self._cond = threading.Condition()
        self._pending: list[tuple[dict, dict]] = []
        self._busy = False
        self.calls = self.requests = 0          # network batches and requests served (for logs and tests)

    def _score(self, batch: list[tuple[dict, dict]]) -> None:
        requests = [req for req, _ in batch]
        try:
            if hasattr(self.service, "score_many"):
                results = self.service.score_many(requests)
            else:                                # e.g. the oracle: one call per request
                results = [self.service.score(**req) for req in requests]
            for (_, slot), result in zip(batch, results):
                slot["result"] = result
        except Exception as exc:                 # every waiting caller gets the error
            for _, slot in batch:
                slot["error"] = exc
        self.calls, self.requests = self.calls + 1, self.requests + len(batch)

    def score(self, **request):
        slot: dict = {}
        with self._cond:
            self._pending.append((request, slot))
            self._cond.notify_all()
            deadline = time.monotonic() + self.max_wait
            while True:
                if "result" in slot or "error" in slot:
                    break
                if not self._busy and (len(self._pending) >= self.clients or time.monotonic() >= deadline):
                    batch, self._pending, self._busy = self._pending, [], True
                    self._cond.release()
                    try:
                        self._score(batch)
                    finally:
                        self._cond.acquire()
                        self._busy = False
                        self._cond.notify_all()
                    continue
                self._cond.wait(timeout=max(deadline - time.monotonic(), 1e-3))
        if "error" in slot:
            raise slot["error"]
        return slot["result"]


def _remote_score(request: dict):
    return _SCORER.score(**request)


def _options(host: str, port: int, threads: int):
    return rpc.TensorPipeRpcBackendOptions(init_method=f"tcp://{host}:{port}", num_worker_threads=threads)


class PriorsServer:
    """Serves `service` to `clients` workers: `start()` returns at once (the RPC group forms while
    the workers start), `wait()` blocks until it has formed, `close()` ends it."""

    def __init__(self, service, clients: int, host: str, port: int, max_wait: float = 0.02):
        self.scorer = BatchingScorer(service, clients, max_wait)
        self.clients, self.host, self.port = int(clients), host, int(port)
        self._thread, self._error = None, None

    def _init(self) -> None:
        try:
            rpc.init_rpc(SERVER_NAME, rank=0, world_size=self.clients + 1,
                         rpc_backend_options=_options(self.host, self.port, max(16, 4 * self.clients)))
        except Exception as exc:
            self._error = exc

    def start(self) -> "PriorsServer":
        global _SCORER
        _SCORER = self.scorer
        self._thread = threading.Thread(target=self._init, daemon=True)
        self._thread.start()
        return self

    def wait(self, timeout: float = 300.0) -> None:
        self._thread.join(timeout)
        if self._error is not None:
            raise self._error
        if self._thread.is_alive():
            raise TimeoutError(f"the priors service's RPC group did not form in {timeout:.0f} s")

    def close(self) -> None:
        global _SCORER
        if self._thread is not None and not self._thread.is_alive() and self._error is None:
            rpc.shutdown(graceful=False)
        _SCORER = None


class RemotePriors:
    """A worker's client: the service interface, answered by the server's BatchingScorer."""

    def score(self, points, valid, scene_id=None, states=None, superpoints=None, point_index=None):
        request = dict(points=points, valid=valid, scene_id=scene_id, states=states, superpoints=superpoints)
        return rpc.rpc_sync(SERVER_NAME, _remote_score, args=(request,))


def connect_priors(worker: int, clients: int, host: str, port: int) -> RemotePriors:
    """Join the priors server's RPC group as worker `worker` of `clients` (blocks until it forms)."""
    rpc.init_rpc(f"collector{worker}", rank=worker + 1, world_size=clients + 1,
                 rpc_backend_options=_options(host, port, 4))
    atexit.register(rpc.shutdown, graceful=False)
    return RemotePriors()
