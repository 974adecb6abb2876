"""Seeds: one integer per entry point, child streams derived from it by name."""
from __future__ import annotations

import hashlib
import random

import numpy as np


def _name_code(name: str) -> int:
    return int.from_bytes(hashlib.sha256(name.encode()).digest()[:8], "little")


def derive_seed(seed: int, *names: str | int) -> int:
    """A 63-bit seed depending only on `seed` and the names (stable across runs and machines)."""
    words = [int(seed)] + [n if isinstance(n, int) else _name_code(n) for n in names]
    return int(np.random.SeedSequence(words).generate_state(2, dtype=np.uint32).view(np.uint64)[0] >> 1)


def make_rng(seed: int, *names: str | int) -> np.random.Generator:
    """A numpy generator for the stream `names` of `seed`."""
    return np.random.default_rng(derive_seed(seed, *names))


def seed_everything(seed: int, deterministic: bool = True) -> None:
    """Seed Python, numpy's global state and torch (CPU and CUDA). deterministic: torch's
    deterministic algorithms (`run.deterministic`). Without them the CPU's threaded `index_add_`,
    the backward of the sparse convolutions' gathers, sums gradients in a varying order: the same
    seed gave PPO losses apart by 1e-8 at the first iteration and 2e-5 by the sixth."""
    import os

    import torch

    random.seed(seed)
    np.random.seed(seed % 2**32)
    torch.manual_seed(seed)
    if deterministic:     # cuBLAS needs a fixed workspace to be deterministic; set before CUDA starts
        os.environ.setdefault("CUBLAS_WORKSPACE_CONFIG", ":4096:8")
    torch.use_deterministic_algorithms(bool(deterministic), warn_only=True)
