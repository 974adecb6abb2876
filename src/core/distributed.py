"""Data-parallel training across processes on torch.distributed (`torchrun --nproc-per-node N`).

torchrun starts N copies of `python -m src.train STAGE ...` and sets RANK, WORLD_SIZE, LOCAL_RANK,
MASTER_ADDR and MASTER_PORT; `init_distributed` joins them into one process group (gloo on CPU,
nccl on CUDA, each rank on GPU LOCAL_RANK). Without those variables it is one process of world 1,
and every helper here is the identity, so the single-process path is unchanged.

The stages keep the global batch: each step's batch is drawn exactly as in one process, and rank
r trains on its share `shard(batch)` = items r, r + N, ... . DistributedDataParallel averages the
gradients over ranks, so a loss that is a mean over the global batch is written on each rank as
N x (its own sum) / (the global count), the count all-reduced (`Distributed.global_count`).
Only rank 0 writes logs, checkpoints and results.
"""
from __future__ import annotations

import os
from dataclasses import dataclass

import torch
import torch.distributed as dist

from src.core.device import resolve_device
from src.core.errors import GrabsError


@dataclass(frozen=True)
class Distributed:
    rank: int = 0
    world: int = 1

    @property
    def enabled(self) -> bool:
        return self.world > 1

    @property
    def is_main(self) -> bool:
        return self.rank == 0

    def shard(self, items: list) -> list:
        """This rank's share of a global batch: items rank, rank + world, ..."""
        return list(items[self.rank::self.world])

    def global_count(self, count: torch.Tensor) -> torch.Tensor:
        """Sum of a (detached) count over ranks; the count itself in one process."""
        if not self.enabled:
            return count
        total = count.detach().clone()
        dist.all_reduce(total)
        return total

    def mean_over_ranks(self, values: dict[str, float]) -> dict[str, float]:
        """Average logged scalars over ranks (each rank's value is already its share of the mean)."""
        if not self.enabled:
            return values
        keys = list(values)
        t = torch.tensor([float(values[k]) for k in keys], dtype=torch.float64)
        dist.all_reduce(t)
        return {k: float(v) / self.world for k, v in zip(keys, t.tolist())}

    def barrier(self) -> None:
        if self.enabled:
            dist.barrier()

    def broadcast(self, obj):
        """Rank 0's picklable `obj` on every rank."""
        if not self.enabled:
            return obj
        box = [obj]
        dist.broadcast_object_list(box, src=0)
        return box[0]

    def wrap(self, model: torch.nn.Module) -> torch.nn.Module:
        """The model under DistributedDataParallel (gradients averaged over ranks) or itself."""
        if not self.enabled:
            return model
        from torch.nn.parallel import DistributedDataParallel

        device = next(model.parameters()).device
        return DistributedDataParallel(model, device_ids=[device.index] if device.type == "cuda" else None)


SINGLE = Distributed()
_current = SINGLE


def current() -> Distributed:
    """The process group this process joined (`SINGLE` when it runs alone)."""
    return _current


def world_size() -> int:
    """The number of processes torchrun started (1 without torchrun)."""
    return int(os.environ.get("WORLD_SIZE", "1"))


def init_distributed(device_name) -> tuple[Distributed, str]:
    """Join torchrun's process group (world 1 without torchrun). Returns the context and the device
    this rank trains on: `cuda` becomes `cuda:LOCAL_RANK` under torchrun."""
    global _current
    world = world_size()
    if world <= 1:
        return SINGLE, device_name
    rank, local_rank = int(os.environ["RANK"]), int(os.environ.get("LOCAL_RANK", "0"))
    device = resolve_device(device_name)
    if device.type == "cuda":
        if torch.cuda.device_count() <= local_rank:
            raise GrabsError(f"torchrun started local rank {local_rank} but this host has {torch.cuda.device_count()} GPU(s)")
        device_name = f"cuda:{local_rank}"
        torch.cuda.set_device(local_rank)
    if not dist.is_initialized():
        dist.init_process_group("nccl" if device.type == "cuda" else "gloo", rank=rank, world_size=world)
    _current = Distributed(rank, world)
    return _current, device_name


def shutdown() -> None:
    global _current
    if _current.enabled and dist.is_initialized():
        dist.destroy_process_group()
    _current = SINGLE
