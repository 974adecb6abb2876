"""Sparse 3D convolutions on `SparseTensor`: submanifold, strided (down) and transposed (up).

Every convolution is gather → per-offset matmul → scatter-add over a cached `KernelMap`; the only
Python loop is over kernel offsets (27 or 8), never over voxels, and autograd differentiates
`index_select` / `mm` / `index_add_` directly. (A gather-GEMM over each output's full neighbour
table measured 1.3-7x slower at every level of the paper-size network on 2 cores: surface voxels
have 7-11 of their 27 neighbours, so the dense product does about three times the work;
docs/benchmarks.md.)

Weight layout and the dense equivalent (dense `conv3d` is cross-correlation):
  weight (K^3, c_in, c_out); index k = (a * K + b) * K + c for kernel cell (a, b, c).
  - SubmanifoldConv3d: cell (a, b, c) multiplies the input at offset (a, b, c) - K//2, i.e.
    out[p] = sum_k in[p + d_k] @ W_k = conv3d(grid, W', padding=K//2) read at the active sites,
    with W' = weight.reshape(K, K, K, c_in, c_out).permute(4, 3, 0, 1, 2) (c_out, c_in, K, K, K).
  - SparseConv3d (kernel = stride = s): out[q] = sum_o in[s q + o] @ W_o, o in [0, s)^3,
    = conv3d(grid, W', stride=s) read at the active coarse sites, W' as above.
  - SparseConvTranspose3d (kernel = stride = s): out[s q + o] = in[q] @ W_o
    = conv_transpose3d(grid, W'', stride=s) read at the target sites,
    W'' = weight.reshape(s, s, s, c_in, c_out).permute(3, 4, 0, 1, 2) (c_in, c_out, s, s, s).
"""
from __future__ import annotations

import math

import torch
from torch import nn

from segmentation.sparse_tensor import KernelMap, SparseTensor
from src.core.errors import GrabsError


def apply_kernel_map(feats: torch.Tensor, weight: torch.Tensor, kmap: KernelMap) -> torch.Tensor:
    """Sum over pairs of feats[in] @ weight[k] into rows `out`: (M_in, c_in) -> (n_out, c_out)."""
    if kmap.identity >= 0:
        out = feats @ weight[kmap.identity]          # (M, c_out): each site is its own centre
    else:
        out = feats.new_zeros(kmap.n_out, weight.shape[2])
    b = kmap.bounds
    for k in range(len(b) - 1):
        if b[k + 1] > b[k]:
            # Scatter each offset straight away: a single scatter of the concatenated products
            # measured slower (the concatenation copies all P x c_out rows once more).
            # .to(out.dtype): under autocast the product is bf16/fp16 while a zero-initialised
            # accumulator keeps the features' dtype (a no-op without autocast)
            out = out.index_add_(0, kmap.out_idx[b[k]:b[k + 1]],
                                 (feats.index_select(0, kmap.in_idx[b[k]:b[k + 1]]) @ weight[k]).to(out.dtype))
    return out


class _SparseConvBase(nn.Module):
    """Holds weight (kernel_volume, c_in, c_out) and optional bias (c_out,), kaiming-uniform init."""

    def __init__(self, c_in: int, c_out: int, kernel_volume: int, fan_in: int, bias: bool) -> None:
        super().__init__()
        self.c_in, self.c_out, self.fan_in = c_in, c_out, fan_in
        self.weight = nn.Parameter(torch.empty(kernel_volume, c_in, c_out))
        self.bias = nn.Parameter(torch.empty(c_out)) if bias else None
        self.reset_parameters()

    def reset_parameters(self) -> None:
        # Kaiming uniform for ReLU (gain sqrt 2): bound = sqrt(6 / fan_in). The fan-in counts all
        # kernel cells although sparse sites have fewer neighbours; the norms that follow absorb it.
        bound = math.sqrt(6.0 / self.fan_in)
        nn.init.uniform_(self.weight, -bound, bound)
        if self.bias is not None:
            nn.init.uniform_(self.bias, -1.0 / math.sqrt(self.fan_in), 1.0 / math.sqrt(self.fan_in))

    def _check(self, x: SparseTensor) -> None:
        if x.feats.shape[1] != self.c_in:
            raise GrabsError(f"{type(self).__name__} expects {self.c_in} input channels, "
                             f"got {x.feats.shape[1]}")

    def _finish(self, out: torch.Tensor) -> torch.Tensor:
        return out if self.bias is None else out + self.bias

    def extra_repr(self) -> str:
        return f"{self.c_in}, {self.c_out}, kernel_volume={self.weight.shape[0]}, bias={self.bias is not None}"


class SubmanifoldConv3d(_SparseConvBase):
    """Output on the input's active sites: out[i] = sum_k W_k in[coords_i + d_k] (existing only)."""

    def __init__(self, c_in: int, c_out: int, kernel_size: int = 3, bias: bool = False) -> None:
        if kernel_size % 2 != 1:
            raise GrabsError(f"submanifold kernel_size must be odd, got {kernel_size}")
        self.kernel_size = kernel_size
        super().__init__(c_in, c_out, kernel_size ** 3, kernel_size ** 3 * c_in, bias)

    def forward(self, x: SparseTensor) -> SparseTensor:
        """x (M, c_in) -> (M, c_out) on the same coords."""
        self._check(x)
        out = apply_kernel_map(x.feats, self.weight, x.submanifold_map(self.kernel_size))
        return x.with_feats(self._finish(out))


class SparseConv3d(_SparseConvBase):
    """Strided conv, kernel = stride: coarse sites unique(floor(coords / s)), sum over children."""

    def __init__(self, c_in: int, c_out: int, kernel_size: int = 2, stride: int = 2, bias: bool = False) -> None:
        if kernel_size != stride or stride < 2:
            raise GrabsError(f"SparseConv3d needs kernel_size == stride >= 2, got {kernel_size}, {stride}")
        self.stride = stride
        super().__init__(c_in, c_out, stride ** 3, stride ** 3 * c_in, bias)

    def forward(self, x: SparseTensor) -> SparseTensor:
        """x (M, c_in) at stride t -> (M', c_out) at stride t * s."""
        self._check(x)
        _, kmap = x.downsample_map(self.stride)
        out = apply_kernel_map(x.feats, self.weight, kmap)
        return x.downsample(self.stride, self._finish(out))


class SparseConvTranspose3d(_SparseConvBase):
    """Up-sampling onto a given finer tensor: each fine site gets W_{offset in parent} · parent."""

    def __init__(self, c_in: int, c_out: int, kernel_size: int = 2, stride: int = 2, bias: bool = False) -> None:
        if kernel_size != stride or stride < 2:
            raise GrabsError(f"SparseConvTranspose3d needs kernel_size == stride >= 2, got {kernel_size}, {stride}")
        self.stride = stride
        # Each output receives exactly one kernel cell: the fan-in is c_in.
        super().__init__(c_in, c_out, stride ** 3, c_in, bias)

    def forward(self, x: SparseTensor, target: SparseTensor) -> SparseTensor:
        """x (M', c_in) at stride t * s -> (M, c_out) on target's coords (stride t).

        Target sites whose parent is not active in x receive zeros (plus bias).
        """
        self._check(x)
        if x.stride != target.stride * self.stride:
            raise GrabsError(f"transposed conv maps stride {x.stride} onto stride {target.stride}, "
                             f"expected a ratio of {self.stride}")
        out = apply_kernel_map(x.feats, self.weight, target.parent_map(x, self.stride))
        return target.with_feats(self._finish(out))
