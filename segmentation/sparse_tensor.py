"""A sparse voxel tensor with a hashed coordinate lookup and cached kernel maps, in plain torch.

Written by hand: no library installable here does sparse convolution on CPU with autograd
(MinkowskiEngine does not build, spconv's CPU backward fails, torchsparse needs CUDA). The
"hash" is a sorted array of linearised int64 keys searched with `torch.searchsorted`, which is
vectorised, deterministic and fast enough for 10^5 voxels.

A kernel map is the list of (input row, output row) pairs that one convolution touches, grouped
by kernel offset; it depends only on coordinates, so it is computed once per level and shared by
every convolution there (see `SparseTensor.with_feats`).
"""
from __future__ import annotations

from dataclasses import dataclass, field

import torch
from torch.profiler import record_function

from src.core.errors import GrabsError

# Spatial padding of the hash box: neighbour keys by addition for kernels up to 2 * 2 + 1.
HASH_PAD = 2


@dataclass(frozen=True)
class KernelMap:
    """(in_idx, out_idx) pairs of one convolution, sorted by kernel index.

    in_idx, out_idx: (P,) int64 rows of the input and output features.
    bounds: K + 1 Python ints; pairs of kernel index k are [bounds[k], bounds[k+1]).
    n_out: number of output rows.
    identity: a kernel index whose pairs are (i, i) for every row (the submanifold centre), left
        out of the pair list and applied as one dense matmul; -1 if none.
    """
    in_idx: torch.Tensor
    out_idx: torch.Tensor
    bounds: tuple[int, ...]
    n_out: int
    identity: int = -1


def linearise(coords: torch.Tensor, lo: torch.Tensor, extent: torch.Tensor) -> torch.Tensor:
    """Row-major int64 keys (Q,) of coords (Q, D) inside the box lo + [0, extent) (both (D,))."""
    shifted = coords - lo
    key = shifted[:, 0].clone()
    for d in range(1, coords.shape[1]):
        key = key * extent[d] + shifted[:, d]
    return key


def delinearise(key: torch.Tensor, lo: torch.Tensor, extent: torch.Tensor) -> torch.Tensor:
    """Inverse of `linearise`: keys (Q,) -> coords (Q, D)."""
    cols = []
    for d in range(extent.shape[0] - 1, 0, -1):
        cols.append(key % extent[d])
        key = torch.div(key, extent[d], rounding_mode="floor")
    cols.append(key)
    return torch.stack(cols[::-1], dim=1) + lo


def check_key_range(extent: torch.Tensor) -> None:
    """Raise if the box is too large for int64 keys (coordinates far apart or badly scaled)."""
    if float(torch.prod(extent.double())) >= 2.0 ** 62:
        raise GrabsError(f"voxel grid extent {extent.tolist()} is too large for int64 keys")


def kernel_offsets(kernel_size: int, centred: bool) -> torch.Tensor:
    """Offsets (K^3, 3) int64 in row-major order (x slowest, z fastest).

    centred: offsets in [-(K//2), K//2] (submanifold conv); else in [0, K) (strided conv).
    Row k is the offset that weight index k multiplies (see sparse_conv.py for the dense mapping).
    """
    r = torch.arange(kernel_size) - (kernel_size // 2 if centred else 0)
    return torch.cartesian_prod(r, r, r).reshape(-1, 3)


@dataclass
class SparseTensor:
    """Active voxels of a batch of scenes at one resolution.

    coords: (M, 4) int64 [batch, x, y, z], integer voxel coordinates at this level (a voxel of
        level stride s covers s^3 voxels of the input grid).
    feats: (M, C) float features, row i belongs to coords[i].
    stride: the level's stride relative to the input voxel grid (1, 2, 4, ...).
    cache: kernel maps and the coordinate hash, shared by all tensors on the same coords.
    """
    coords: torch.Tensor
    feats: torch.Tensor
    stride: int = 1
    cache: dict = field(default_factory=dict, repr=False)

    def __post_init__(self) -> None:
        if self.coords.ndim != 2 or self.coords.shape[1] != 4:
            raise GrabsError(f"SparseTensor coords must be (M, 4), got {tuple(self.coords.shape)}")
        if self.feats.ndim != 2 or self.feats.shape[0] != self.coords.shape[0]:
            raise GrabsError(f"SparseTensor feats must be (M, C) with M={self.coords.shape[0]}, "
                             f"got {tuple(self.feats.shape)}")
        if self.coords.dtype != torch.int64:
            raise GrabsError(f"SparseTensor coords must be int64, got {self.coords.dtype}")

    def __len__(self) -> int:
        return self.coords.shape[0]

    def with_feats(self, feats: torch.Tensor) -> SparseTensor:
        """Same coords (and cached maps) with new features (M, C')."""
        return SparseTensor(self.coords, feats, self.stride, self.cache)

    # -- hashed lookup ------------------------------------------------------------------------

    def _hash(self) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor]:
        """(lo (4,), extent (4,), keys (M,), sorted keys (M,), order (M,)), keys[order] sorted.

        The box is padded by HASH_PAD voxels on each spatial side, so the key of a neighbour
        coords + d (|d| <= HASH_PAD) is simply key + linearised(d): no clamping, no aliasing.
        """
        if "hash" not in self.cache:
            if len(self) == 0:
                raise GrabsError("SparseTensor has no active voxels")
            pad = torch.tensor([0, HASH_PAD, HASH_PAD, HASH_PAD], device=self.coords.device)
            lo = self.coords.min(dim=0).values - pad
            extent = self.coords.max(dim=0).values + pad - lo + 1
            check_key_range(extent)
            keys = linearise(self.coords, lo, extent)
            sorted_keys, order = torch.sort(keys)
            self.cache["hash"] = (lo, extent, keys, sorted_keys, order)
        return self.cache["hash"]

    def _find(self, keys: torch.Tensor) -> torch.Tensor:
        """Row (...) of each key (...) that is active, else -1 (keys must be in the box)."""
        _, _, _, sorted_keys, order = self._hash()
        pos = torch.searchsorted(sorted_keys, keys).clamp_(max=len(sorted_keys) - 1)
        return torch.where(sorted_keys[pos] == keys, order[pos], torch.full_like(pos, -1))

    def lookup(self, query: torch.Tensor) -> torch.Tensor:
        """Row index (Q,) int64 of each query coordinate (Q, 4), or -1 where it is not active."""
        lo, extent = self._hash()[:2]
        inside = ((query >= lo) & (query < lo + extent)).all(dim=1)
        # Out-of-box queries would alias other keys: clamp them into the box, then reject.
        keys = linearise(torch.minimum(torch.maximum(query, lo), lo + extent - 1), lo, extent)
        found = self._find(keys)
        return torch.where(inside, found, torch.full_like(found, -1))

    # -- kernel maps --------------------------------------------------------------------------

    def submanifold_map(self, kernel_size: int) -> KernelMap:
        """Pairs (neighbour j -> site i) for out[i] = sum_k W_k in[coords_i + offset_k].

        Output rows = input rows; the centre offset is marked as `identity` (every site is its
        own centre neighbour), so its M pairs are not stored.
        """
        key = ("subm", kernel_size)
        if key not in self.cache:
            with record_function("seg.kernel_maps"):
                self.cache[key] = self._submanifold_map(kernel_size)
        return self.cache[key]

    def _submanifold_map(self, kernel_size: int) -> KernelMap:
        r = kernel_size // 2
        if r > HASH_PAD:
            raise GrabsError(f"submanifold kernel_size {kernel_size} exceeds {2 * HASH_PAD + 1}")
        offsets = kernel_offsets(kernel_size, centred=True).to(self.coords.device)  # (K3, 3)
        centre = offsets.shape[0] // 2
        _, extent, keys, _, _ = self._hash()
        delta = (offsets[:centre, 0] * extent[2] + offsets[:centre, 1]) * extent[3] + offsets[:centre, 2]
        # Offsets k < centre only: offset k3-1-k is -offset_k, whose pairs are the same
        # pairs reversed (j = i + d  <=>  i = j - d). Halves the searches.
        nbr = self._find(keys.unsqueeze(0) + delta.unsqueeze(1))                    # (centre, M)
        found = nbr >= 0
        k_idx, site = found.nonzero(as_tuple=True)      # sorted by k, then by site
        nbr = nbr[k_idx, site]
        counts = torch.bincount(k_idx, minlength=centre).tolist()
        ends = torch.cumsum(torch.tensor([0] + counts), 0).tolist()
        ins, outs = [nbr[:0]], [site[:0]]               # (a 1x1x1 kernel has no pairs)
        for k in range(centre):                          # offsets before the centre
            ins.append(nbr[ends[k]:ends[k + 1]])
            outs.append(site[ends[k]:ends[k + 1]])
        for k in range(centre - 1, -1, -1):              # their mirrors, in kernel order
            ins.append(site[ends[k]:ends[k + 1]])
            outs.append(nbr[ends[k]:ends[k + 1]])
        all_counts = counts + [0] + counts[::-1]
        bounds = tuple(torch.cumsum(torch.tensor([0] + all_counts), 0).tolist())
        return KernelMap(torch.cat(ins), torch.cat(outs), bounds, len(self), identity=centre)

    def downsample_map(self, stride: int) -> tuple[torch.Tensor, KernelMap]:
        """Coarse coords (M', 4) = unique(floor(coords / stride)) per batch, and the child map.

        The map's pairs are (child i -> parent j) with kernel index = the child's offset
        coords_i - stride * parent_j in [0, stride)^3, row-major. Coarse rows are sorted by
        (batch, x, y, z), so the result is deterministic.
        """
        key = ("down", stride)
        if key not in self.cache:
            with record_function("seg.kernel_maps"):
                self.cache[key] = self._downsample_map(stride)
        return self.cache[key]

    def _downsample_map(self, stride: int) -> tuple[torch.Tensor, KernelMap]:
        xyz = torch.div(self.coords[:, 1:], stride, rounding_mode="floor")
        parent_xyz = torch.cat([self.coords[:, :1], xyz], dim=1)
        lo = parent_xyz.min(dim=0).values
        extent = parent_xyz.max(dim=0).values - lo + 1
        keys = linearise(parent_xyz, lo, extent)
        uniq, parent = torch.unique(keys, sorted=True, return_inverse=True)
        coarse = delinearise(uniq, lo, extent)
        child = self.coords[:, 1:] - stride * xyz                                  # (M, 3)
        k_of = (child[:, 0] * stride + child[:, 1]) * stride + child[:, 2]
        k_sorted, perm = torch.sort(k_of, stable=True)
        counts = torch.bincount(k_sorted, minlength=stride ** 3)
        bounds = (0, *torch.cumsum(counts, 0).tolist())
        return coarse, KernelMap(perm, parent[perm], bounds, coarse.shape[0])

    def downsample(self, stride: int, feats: torch.Tensor) -> SparseTensor:
        """The coarse tensor (coords from `downsample_map`) carrying feats (M', C)."""
        coarse, _ = self.downsample_map(stride)
        # One coarse tensor per level keeps its own cache (hash, maps) for every conv there; it is
        # stored featureless so the cache holds no activations or autograd graph.
        key = ("coarse", stride)
        if key not in self.cache:
            empty = feats.new_empty(coarse.shape[0], 0)
            self.cache[key] = SparseTensor(coarse, empty, self.stride * stride)
        return self.cache[key].with_feats(feats)

    def parent_map(self, coarse: SparseTensor, stride: int) -> KernelMap:
        """Pairs (parent j in `coarse` -> child i in self), kernel index = child offset.

        Children whose parent is not active in `coarse` get no pair. When `coarse` came from
        `self.downsample`, the down map is reused with its direction flipped.
        """
        cached = self.cache.get(("coarse", stride))
        if cached is not None and cached.coords is coarse.coords:
            _, down = self.downsample_map(stride)
            return KernelMap(down.out_idx, down.in_idx, down.bounds, len(self))
        xyz = torch.div(self.coords[:, 1:], stride, rounding_mode="floor")
        parent = coarse.lookup(torch.cat([self.coords[:, :1], xyz], dim=1))
        child = self.coords[:, 1:] - stride * xyz
        k_of = (child[:, 0] * stride + child[:, 1]) * stride + child[:, 2]
        k_of = torch.where(parent >= 0, k_of, torch.full_like(k_of, stride ** 3))  # drop orphans
        k_sorted, perm = torch.sort(k_of, stable=True)
        counts = torch.bincount(k_sorted, minlength=stride ** 3 + 1)[: stride ** 3]
        bounds = (0, *torch.cumsum(counts, 0).tolist())
        perm = perm[: bounds[-1]]
        return KernelMap(parent[perm], perm, bounds, len(self))

    def parents(self, stride: int) -> torch.Tensor:
        """Row (M,) in the coarse tensor of `downsample_map(stride)` holding each voxel."""
        _, kmap = self.downsample_map(stride)
        parent = torch.empty_like(kmap.in_idx)
        parent[kmap.in_idx] = kmap.out_idx
        return parent
