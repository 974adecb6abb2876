"""Reward cost: containers scored per second by a naive loop, the batched service, and the batched
service with a warm verdict cache — on the same containers from synthetic rooms, in one run.

  python benchmarks/bench_reward.py PRIOR_BUNDLE [--rooms 4] [--per-room 50] [--points 1024]
                                    [--lipschitz 2] [--repeats 3] [--out results/bench]
                                    [--objects-cache DIR] [--device cpu|cuda]

Containers: per room, `--per-room` cylinders at random scene points with radii on the action
lattice (1.5 x 0.75^k), their points subsampled or padded to `--points`. The naive loop scores one
container at a time on the dense grid (the authors' way); the batched service scores each room's
containers in one call with the coarse-to-fine grid; the warm pass repeats it with every verdict
cached. The three take turns `--repeats` times; each reports its median run. Verdicts must be
identical in all three and across repeats, bit for bit (checked, and reported). The breakdown
times each step of the service (`PriorService.stage_seconds`). Writes `reward.json` and
`reward.md`.
"""
from __future__ import annotations

import argparse
import resource
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from benchmarks.common import machine, write_results  # noqa: E402
from priors.coarse_to_fine import sdf_volume_coarse_to_fine  # noqa: E402
from priors.bundle import load_prior_bundle  # noqa: E402
from priors.service import VERDICT_STEPS, PriorService  # noqa: E402
from priors.verdict_cache import VerdictCache  # noqa: E402
from priors.verdict_settings import VerdictSettings  # noqa: E402
from src.core.config import load_config  # noqa: E402
from src.core.device import CPU, resolve_device  # noqa: E402
from src.geometry.mesh_extraction import grid_points  # noqa: E402
from src.data.object_store import ObjectStore  # noqa: E402
from src.data.rooms import generate_room  # noqa: E402


def containers_of(scene, rng: np.random.Generator, n: int, k: int):
    """n containers of one scene -> points (n, k, 3), valid (n, k), states (n, 3)."""
    pts, valid, states = np.zeros((n, k, 3), np.float32), np.zeros((n, k), bool), np.zeros((n, 3))
    for i in range(n):
        centre = scene.points[rng.integers(scene.num_points), :2]
        radius = 1.5 * 0.75 ** int(rng.integers(0, 7))
        inside = np.flatnonzero(np.linalg.norm(scene.points[:, :2] - centre, axis=1) < radius)
        sel = inside[rng.permutation(len(inside))[:k]]
        pts[i, :len(sel)], valid[i, :len(sel)] = scene.points[sel], True
        states[i] = (*centre, radius)
    return pts, valid, states


def grid_diagnostics(service: PriorService, rooms) -> dict:
    """How much of the 32³ grid the coarse-to-fine pass evaluates for the candidates of these
    containers, and the decoder's largest gradient norm on the grid nodes (the exactness of the
    coarse-to-fine grid assumes the bound `service.lipschitz`; a larger measured gradient means
    the identical-verdicts check above is what vouches for it)."""
    import torch

    z = torch.cat([service.candidate_latents(pts, valid) for _, pts, valid, _ in rooms])
    if len(z) == 0:
        return {"candidates": 0, "evaluated_fraction": float("nan"), "lipschitz": service.lipschitz,
                "max_gradient_median": float("nan"), "max_gradient_max": float("nan")}
    r, e = service.settings.grid_resolution, service.settings.grid_extent
    _, stats = sdf_volume_coarse_to_fine(service.prior.sdf_from_condition, service.prior.sdf_condition(z),
                                         r, e, lipschitz=service.lipschitz)
    nodes = torch.from_numpy(grid_points(r, e)[0]).float().to(z.device)
    grads = []
    for i in range(len(z)):
        q = nodes[None].clone().requires_grad_(True)
        (g,) = torch.autograd.grad(service.prior.sdf(z[i:i + 1], q).sum(), q)
        grads.append(float(g.norm(dim=-1).max()))
    return {"candidates": int(len(z)), "evaluated_fraction": float(stats["fraction"]), "lipschitz": service.lipschitz,
            "max_gradient_median": float(np.median(grads)), "max_gradient_max": float(np.max(grads))}


def main(argv: list[str] | None = None) -> dict:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("prior", help="a prior bundle (checkpoints/prior.pt) or its run directory")
    p.add_argument("--rooms", type=int, default=4)
    p.add_argument("--per-room", type=int, default=50)
    p.add_argument("--points", type=int, default=1024)
    p.add_argument("--lipschitz", type=float, default=2.0, help="the coarse-to-fine grid's bound (prior.service.lipschitz)")
    p.add_argument("--repeats", type=int, default=3, help="timed runs per scorer, taking turns; the median is reported")
    p.add_argument("--out", default="results/bench")
    p.add_argument("--objects-cache", default=None, help="cache the generated objects there (default: no cache)")
    p.add_argument("--device", default=CPU.type, help="where the prior's networks run: cpu | cuda | cuda:N")
    args = p.parse_args(argv)
    bundle = load_prior_bundle(args.prior, resolve_device(args.device))
    data_cfg = load_config(["experiment=quick"]).data
    store = ObjectStore(data_cfg, 0, cache_dir=args.objects_cache)
    rng = np.random.default_rng(0)
    rooms = []
    for r in range(args.rooms):
        scene = generate_room(store, data_cfg, "test", 60_000 + r)
        rooms.append((scene.scene_id, *containers_of(scene, rng, args.per_room, args.points)))
    settings = VerdictSettings.from_bundle(bundle)
    n = args.rooms * args.per_room

    # the scorers take turns, `--repeats` times (machine drift hits both alike); each reports its
    # median run, and the breakdown is that run's
    runs = {"naive": [], "batched": [], "warm": []}
    for _ in range(args.repeats):
        naive = PriorService.from_bundle(bundle, settings, coarse_to_fine=False)
        t0 = time.perf_counter()
        out = [[naive.score(pts[i:i + 1], valid[i:i + 1]) for i in range(len(pts))] for _, pts, valid, _ in rooms]
        runs["naive"].append((time.perf_counter() - t0, naive, out))
        batched = PriorService.from_bundle(bundle, settings, cache=VerdictCache(max_entries=100_000),
                                           lipschitz=args.lipschitz)
        t0 = time.perf_counter()
        out = [batched.score(pts, valid, scene_id=sid, states=st) for sid, pts, valid, st in rooms]
        runs["batched"].append((time.perf_counter() - t0, batched, out))
        t0 = time.perf_counter()
        out = [batched.score(pts, valid, scene_id=sid, states=st) for sid, pts, valid, st in rooms]
        runs["warm"].append((time.perf_counter() - t0, batched, out))
    median = {k: sorted(v, key=lambda r: r[0])[len(v) // 2] for k, v in runs.items()}
    (t_naive, naive, naive_out), (t_batched, batched, batched_out) = median["naive"], median["batched"]
    t_warm, _, warm_out = median["warm"]
    cache, reconstructions = batched.cache, batched.reconstructions
    stages = {name: {**svc.stage_seconds, "other": total - sum(svc.stage_seconds.values())}
              for name, svc, total in (("naive", naive, t_naive), ("batched", batched, t_batched))}

    # a verdict = positive flag + candidate mask + Chamfer: batching must not change one (no
    # container's result depends on the containers scored with it), so every run of every scorer
    # is compared with the naive loop's, bit for bit
    def verdicts(out, per_container: bool):
        rows = [o for room in out for o in room] if per_container else out
        cat = lambda f: np.concatenate([f(o) for o in rows])  # noqa: E731
        return cat(lambda o: o.positive), cat(lambda o: o.mask), cat(lambda o: o.chamfer)

    ref_pos, ref_mask, ref_cd = verdicts(naive_out, True)
    every = [verdicts(r[2], k == "naive") for k, v in runs.items() for r in v]
    same_positive = all(np.array_equal(pos, ref_pos) for pos, _, _ in every)
    same = all(np.array_equal(pos, ref_pos) and np.array_equal(mask, ref_mask) and np.array_equal(cd, ref_cd)
               for pos, mask, cd in every)
    _, bat_mask, bat_cd = verdicts(batched_out, False)
    per_row = (bat_mask != ref_mask).sum(1)
    mask_mismatch, mask_diff = int((per_row > 0).sum()), int(per_row.max())
    both = np.isfinite(ref_cd) | np.isfinite(bat_cd)
    cd_diff = float(np.abs(ref_cd[both] - bat_cd[both]).max()) if both.any() else 0.0
    positives = int(sum(b.positive.sum() for b in batched_out))
    grid = grid_diagnostics(batched, rooms)
    result = {"machine": machine(), "device": str(batched.device), "prior": str(bundle["path"]), "containers": n,
              "points": args.points,
              "positives": positives, "reconstructions": reconstructions, "identical_verdicts": same,
              "identical_positives": same_positive, "containers_with_mask_differences": mask_mismatch,
              "max_mask_difference_points": mask_diff,
              "max_chamfer_difference": cd_diff,
              "naive_per_s": n / t_naive, "batched_per_s": n / t_batched, "warm_per_s": n / t_warm,
              "repeats": args.repeats, "run_seconds": {k: [r[0] for r in v] for k, v in runs.items()},
              "batched_speedup": t_naive / t_batched, "warm_speedup": t_naive / t_warm,
              "seconds_per_reconstruction_batched": t_batched / max(reconstructions, 1),
              "peak_rss_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0, "cache": cache.stats(),
              "grid": grid, "stage_seconds": stages,
              # what batching could reach at best if a step cost the batched service nothing
              "speedup_bound_free_grid": t_naive / (t_batched - stages["batched"]["grid"]),
              "speedup_bound_free_grid_and_surface": t_naive / (t_batched - stages["batched"]["grid"]
                                                                - stages["batched"]["surface"])}
    lines = [f"Machine: {result['machine']}; networks on {result['device']}; prior {result['prior']}", "",
             "| scorer | containers/s | × naive |", "|---|---|---|",
             f"| naive per-container loop, dense grid | {result['naive_per_s']:.2f} | 1.0 |",
             f"| batched service, coarse-to-fine grid | {result['batched_per_s']:.2f} | {result['batched_speedup']:.1f} |",
             f"| batched service, warm cache | {result['warm_per_s']:.0f} | {result['warm_speedup']:.0f} |", "",
             f"{n} containers of {args.points} points from {args.rooms} synthetic rooms, median of {args.repeats} "
             f"runs per scorer (taking turns); {positives} positive; "
             f"{reconstructions} reconstructions ({result['seconds_per_reconstruction_batched']:.3f} s of batched time "
             f"each, an upper bound); identical verdicts, bit for bit over all repeats: {same}; "
             f"identical positives: {same_positive}; candidate masks differ in {mask_mismatch} "
             f"containers by at most {mask_diff} points; Chamfer within {cd_diff:.1e}; "
             f"peak RSS {result['peak_rss_mb']:.0f} MB.", "",
             f"Coarse-to-fine on these candidates: {100 * grid['evaluated_fraction']:.0f}% of the grid nodes evaluated "
             f"(Lipschitz bound {grid['lipschitz']:g}); largest |∇sdf| on the grid nodes, per candidate: median "
             f"{grid['max_gradient_median']:.1f}, max {grid['max_gradient_max']:.1f}.", "",
             "Where the time goes (wall seconds over all containers, the same run):", "",
             "| step | naive loop (s) | batched service (s) | × |", "|---|---|---|---|"]
    for step in (*VERDICT_STEPS, "other"):
        a, b = stages["naive"][step], stages["batched"][step]
        lines.append(f"| {step} | {a:.3f} | {b:.3f} | {a / b if b > 0 else float('nan'):.1f} |")
    lines += [f"| total | {t_naive:.3f} | {t_batched:.3f} | {result['batched_speedup']:.1f} |", "",
              f"Bound: were the grid free, batched would reach {result['speedup_bound_free_grid']:.1f}× the naive loop; "
              f"were the grid and the surface step free, {result['speedup_bound_free_grid_and_surface']:.1f}×."]
    write_results(args.out, "reward", result, lines)
    return result


if __name__ == "__main__":
    main()
