"""Coarse-to-fine versus dense SDF volumes for a paper-size decoder (5 residual blocks, width 256).

  python benchmarks/bench_grid.py [--threads 1] [--out results/bench]

The decoder is first fitted for 200 steps to eight spheres (radius 0.15-0.45), so its level sets
are realistic; its largest measured gradient is reported beside the Lipschitz bound used. For
each grid size and batch: the best-of-n time of the dense grid and of the coarse-to-fine grid,
the fraction of nodes evaluated, the largest difference on evaluated nodes, and whether the
marching-cubes meshes are identical. Writes `grid.json` and `grid.md`.
"""
from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

import torch  # noqa: E402

from benchmarks.common import machine, write_results  # noqa: E402
from priors.coarse_to_fine import sdf_volume_coarse_to_fine, sdf_volume_dense  # noqa: E402
from priors.sdf_decoder import SDFDecoder  # noqa: E402
from src.geometry.mesh_extraction import mesh_from_volume  # noqa: E402

EXTENT = 0.55


def fitted_decoder() -> tuple[SDFDecoder, torch.Tensor, float]:
    torch.manual_seed(0)
    dec = SDFDecoder(128, 256, 5)
    radii, codes = torch.linspace(0.15, 0.45, 8), torch.randn(8, 128)
    opt = torch.optim.Adam(dec.parameters(), 1e-3)
    for _ in range(200):
        uniform = (torch.rand(8, 512, 3) * 2 - 1) * EXTENT
        d = torch.randn(8, 512, 3)
        near = d / d.norm(dim=-1, keepdim=True) * radii[:, None, None] + 0.02 * torch.randn(8, 512, 3)
        q = torch.cat([uniform, near], 1)
        loss = (dec(codes, q) - (q.norm(dim=-1) - radii[:, None])).abs().mean()
        opt.zero_grad()
        loss.backward()
        opt.step()
    dec.eval()
    x = ((torch.rand(8, 4096, 3) * 2 - 1) * EXTENT).requires_grad_()
    (g,) = torch.autograd.grad(dec(codes, x).sum(), x)
    return dec, codes, float(g.norm(dim=-1).max())


def best_of(fn, reps: int):
    best, out = float("inf"), None
    for _ in range(reps):
        t0 = time.perf_counter()
        out = fn()
        best = min(best, time.perf_counter() - t0)
    return best, out


def same_meshes(a: np.ndarray, b: np.ndarray) -> bool:
    for va, vb in zip(a, b):
        ma, mb = mesh_from_volume(va, EXTENT), mesh_from_volume(vb, EXTENT)
        if not (np.array_equal(ma.faces, mb.faces) and np.allclose(ma.vertices, mb.vertices, atol=1e-6)):
            return False
    return True


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--threads", type=int, default=1)
    p.add_argument("--out", default="results/bench")
    args = p.parse_args()
    torch.set_num_threads(args.threads)
    dec, codes, max_grad = fitted_decoder()
    fn = lambda z, q: dec(z, q)  # noqa: E731
    rows = []
    with torch.no_grad():
        for res, batch, reps in ((32, 1, 3), (32, 8, 2), (64, 1, 2)):
            z = codes[:batch]
            t_dense, dense = best_of(lambda: sdf_volume_dense(fn, z, res, EXTENT, chunk=4096), reps)
            for lip in (1.0, 2.0):
                t_c2f, (vol, stats) = best_of(lambda: sdf_volume_coarse_to_fine(fn, z, res, EXTENT, lipschitz=lip), reps)
                m = stats["evaluated_mask"]
                rows.append({"resolution": res, "batch": batch, "lipschitz": lip, "dense_s": t_dense, "c2f_s": t_c2f,
                             "speedup": t_dense / t_c2f, "evaluated_fraction": float(stats["fraction"]),
                             "max_abs_diff": float(np.abs(vol[m] - dense[m]).max()),
                             "same_meshes": same_meshes(dense, vol)})
    result = {"machine": machine(), "threads": args.threads, "decoder": "SDFDecoder(128, 256, 5)",
              "max_gradient": max_grad, "rows": rows}
    lines = [f"Machine: {result['machine']}, torch threads: {args.threads}; decoder 5 x 256 fitted to spheres, "
             f"largest measured gradient {max_grad:.2f}", "",
             "| grid | shapes | Lipschitz bound | dense s | coarse-to-fine s | × dense | nodes evaluated | max diff | same mesh |",
             "|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        lines.append(f"| {r['resolution']}³ | {r['batch']} | {r['lipschitz']:.0f} | {r['dense_s']:.2f} | {r['c2f_s']:.3f} | "
                     f"{r['speedup']:.1f} | {100 * r['evaluated_fraction']:.0f}% | {r['max_abs_diff']:.0e} | "
                     f"{'yes' if r['same_meshes'] else 'NO'} |")
    write_results(args.out, "grid", result, lines)


if __name__ == "__main__":
    main()
