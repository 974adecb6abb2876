"""RL collection across worker processes (`rl.collector.workers` > 1), on torchrl's collectors.

`rl.collector.backend` picks the engine:
  process      torchrl's `MultiSyncCollector`: N worker processes on this host (shared-memory weights).
  distributed  torchrl's `DistributedCollector` (sync) over torch.distributed (gloo): N collector
               nodes, rank 0 being this trainer at `rl.collector.tcp_port`; `launcher=mp` starts
               them on this host, `launcher=submitit` as SLURM jobs on other hosts (`rl.collector.slurm`
               goes to submitit's executor; `pip install submitit`). docs/stage2.md has the launch.

Each of the N workers is a process holding its own
`ContainerEnv` over the trainer's scenes, its own in-process priors service (the frozen prior, or
the oracle) and its copy of the actor (`policies.ScenePolicy`, which learns each scene from the
observations' `visit` and `scene_index`). Worker w shows the global visits first + w,
first + w + N, ... (`envs.VisitPlan`), so one batch is N consecutive visits, each a [A, T]
rollout exactly like the single-process `rollout_scene`, naming its scene and carrying its
blocks. The trainer reads the rollouts in visit order, loads each one's scene once (its
`SceneFeed`), writes their positives into its one pseudo-mask buffer, updates PPO on each, then
sends the new weights to the workers with torchrl's `update_policy_weights_`.

Every visit's draws (container slots, actions) are seeded by the visit, so with a fixed policy a
visit's rollout is the same whichever worker ran it, with N = 2 as with N = 1 (`workers=1` here is
torchrl's in-process `Collector`, used by the tests as the single-process reference), and a run
resumed at a batch boundary continues exactly.
"""
from __future__ import annotations

from functools import partial

import torch
from omegaconf import DictConfig, OmegaConf
from tensordict import TensorDict, TensorDictBase

from envs.build import make_env
from src.rl.reward import build_reward_service
from envs.container_env import VisitPlan
from policies.build import DevicePolicy
from policies.scene_policy import SceneFeed, ScenePolicy
from src.core.device import CPU, precision, resolve_device
from src.core.errors import GrabsError


def priors_host(cfg) -> str:
    """Where the workers reach the trainer's shared priors service: localhost, or this host's name when
    the workers are SLURM jobs elsewhere. Torch RPC carries unauthenticated pickle, so whoever reaches
    the service can run code in the trainer: it stays on localhost unless a cluster needs otherwise,
    and a cluster's network must be trusted (docs/safety.md)."""
    import socket

    c = cfg.rl.collector
    return socket.gethostname() if str(c.backend) == "distributed" and str(c.launcher) == "submitit" else "localhost"


def worker_env(cfg: dict, scenes, worker: int, workers: int, first_visit: int):
    """Worker `worker` of `workers`: the training env over `scenes` (the trainer's), showing the visits
    first_visit + worker + k * workers, with its own priors service (built in the worker process),
    or with `rl.collector.priors=shared` a client of the trainer's."""
    cfg = OmegaConf.create(cfg)
    torch.set_num_threads(1)
    plan = VisitPlan(first=first_visit + worker, stride=workers, lead_in=1)
    if str(cfg.rl.collector.priors) == "shared":
        from priors.shared_service import connect_priors

        service = connect_priors(worker, workers, priors_host(cfg), int(cfg.rl.collector.priors_port))
    else:
        service = build_reward_service(cfg, cfg.rl.prior_checkpoint, log=lambda _: None)
    return make_env(cfg, scenes, service, visits=plan)


BACKENDS, LAUNCHERS, PRIORS = ("process", "distributed"), ("mp", "submitit"), ("local", "shared")


class SceneCollection:
    """Batches of `workers` consecutive visits from `first_visit` on, up to `last_visit` (exclusive;
    rounded up to whole batches): `next_batch()` -> [(visit, rollout [A, T])], in visit order;
    `sync_weights()` after each update; `close()`. `feed` shows the actor's encoder its scenes
    (None: a policy without one); the workers get copies of it and of `scenes`."""

    def __init__(self, cfg: DictConfig, actor, feed: SceneFeed | None, scenes, workers: int, first_visit: int,
                 last_visit: int | None = None) -> None:
        from torchrl.collectors import Collector, MultiSyncCollector
        from torchrl.weight_update import SharedMemWeightSyncScheme

        c = cfg.rl.collector
        backend, launcher = str(c.backend), str(c.launcher)
        if backend not in BACKENDS:
            raise GrabsError(f"rl.collector.backend must be one of {', '.join(BACKENDS)}, got {backend!r}")
        if launcher not in LAUNCHERS:
            raise GrabsError(f"rl.collector.launcher must be one of {', '.join(LAUNCHERS)}, got {launcher!r}")
        if str(c.priors) not in PRIORS:
            raise GrabsError(f"rl.collector.priors must be one of {', '.join(PRIORS)}, got {c.priors!r}")
        self.workers, self.first = int(workers), int(first_visit)
        self.server = None
        if str(c.priors) == "shared" and self.workers > 1:
            if str(cfg.prior.kind) == "oracle":
                raise GrabsError("rl.collector.priors=shared serves a trained prior; the oracle stays local (priors=local)")
            from priors.shared_service import PriorsServer

            self.server = PriorsServer(build_reward_service(cfg, cfg.rl.prior_checkpoint), self.workers,
                                       priors_host(cfg), int(c.priors_port)).start()
        a, t = int(cfg.rl.n_agents), int(cfg.rl.max_steps)
        device, amp = resolve_device(cfg.device), precision(cfg.amp)
        self.policy = ScenePolicy(DevicePolicy(actor, device, amp), feed, int(cfg.seed))
        plain = OmegaConf.to_container(cfg, resolve=True)
        envs = [partial(worker_env, plain, scenes, w, self.workers, self.first) for w in range(self.workers)]
        common = dict(frames_per_batch=self.workers * a * t, total_frames=-1, reset_at_each_iter=True,
                      env_device=CPU, storing_device=CPU)
        self.sync_scheme = None
        if backend == "distributed" and self.workers > 1:
            from torchrl.collectors.distributed import DistributedCollector

            batches = -(-(int(last_visit if last_visit is not None else cfg.rl.iterations) - self.first) // self.workers)
            if launcher == "submitit":
                _require_submitit()
            common["total_frames"] = max(batches, 1) * common["frames_per_batch"]   # it has no endless mode
            self.collector = DistributedCollector(envs, self.policy, sync=True, backend="gloo", launcher=launcher,
                                                  tcp_port=int(c.tcp_port), slurm_kwargs=slurm_options(c.slurm), **common)
        elif self.workers == 1:
            self.collector = Collector(envs[0], self.policy, **common)
        else:
            # the collector's default scheme, held here so that `close` shuts it down: left to the
            # garbage collector, its shutdown starts a queue thread inside __del__ and can hang
            self.sync_scheme = SharedMemWeightSyncScheme()
            self.collector = MultiSyncCollector(envs, self.policy, cat_results="stack",
                                                weight_sync_schemes={"policy": self.sync_scheme}, **common)
        if self.server is not None:
            self.server.wait()
        self._batches = iter(self.collector)
        self.batches_done = 0

    def next_batch(self) -> list[tuple[int, TensorDictBase]]:
        data = next(self._batches)
        if self.workers == 1:
            data = data.unsqueeze(0)                   # [1, A, T]
        start = self.first + self.batches_done * self.workers
        self.batches_done += 1
        out = []
        for w in range(self.workers):
            rollout = data[w].exclude("collector").clone()
            visit = int(rollout["visit"][0, 0])
            if visit != start + w:                      # the plan and the collector's resets disagree
                raise GrabsError(f"collector worker {w} showed visit {visit}, expected {start + w}")
            out.append((visit, rollout))
        return out

    def sync_weights(self) -> None:
        """Send the trainer's current actor weights to every worker (torchrl's weight update)."""
        self.collector.update_policy_weights_(TensorDict.from_module(self.policy).data)

    def close(self) -> None:
        """Stop the workers (and the shared-memory weight scheme this object holds)."""
        self.collector.shutdown()
        if self.sync_scheme is not None:
            self.sync_scheme.shutdown()
        if self.server is not None:
            self.server.close()


def slurm_options(s) -> dict:
    """`rl.collector.slurm` -> submitit's executor parameters (a null partition: the cluster's default)."""
    out = {"timeout_min": int(s.timeout_min), "slurm_cpus_per_task": int(s.slurm_cpus_per_task),
           "slurm_gpus_per_node": int(s.slurm_gpus_per_node)}
    if s.slurm_partition is not None:
        out["slurm_partition"] = str(s.slurm_partition)
    return out


def _require_submitit() -> None:
    from importlib.util import find_spec

    if find_spec("submitit") is None:
        raise GrabsError("rl.collector.launcher=submitit needs the submitit package (pip install submitit) "
                         "and a SLURM cluster; launcher=mp runs the collector nodes on this host")
