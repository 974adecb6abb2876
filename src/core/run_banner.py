"""The line `python -m src.train` prints before a stage starts: the experiment, the sizes it will work
through, and a rough time on the 2-core CPU machine: experiment=quick's same stage as measured there
(docs/pipeline.md: the quick run's stage times), scaled by the sizes that drive the stage's work.

The scaling is linear in one product of sizes per stage (`WORK`), so it is an order of magnitude, not
a promise: it leaves out what changes the cost of one unit (wider networks, a GPU, cached data).
"""
from __future__ import annotations

from functools import lru_cache

# experiment=quick's stage on 2 CPU cores, measured (docs/pipeline.md, docs/stage1.md): seconds, words
QUICK_MEASURED = {
    "data": (18 * 60, "quick's 960 objects and 270 rooms took 18 min"),
    "prior": (0.7 * 4000, "the shipped prior's f_G took 0.7 s an iteration of batch 32 on one thread"),
    "rl": (9 * 60, "quick's 150 iterations of 10 agents took 9 min"),
    "joint": (9 * 60, "quick's 150 iterations of 10 agents took 9 min without the joint step"),
    "seg": (12 * 60, "quick's 24 epochs over 200 rooms took 12 min a network"),
    "random_masks": (3 * 60, "quick's random containers took 3 min"),
    "pipeline": (96 * 60, "quick's whole pipeline took 96 min"),
}


def _objects(d) -> int:
    pc = d.objects.per_class
    return len(d.categories) * (int(pc.train) + int(pc.val) + int(pc.test))


def _rooms(d) -> int:
    return sum(int(d.scenes[s]) for s in ("train", "val", "test"))


def _samples(d) -> int:
    o = d.objects
    return int(o.n_surface) + int(o.n_near) + int(o.n_uniform)


# the product of sizes each stage's time is scaled by, and that product in words
WORK = {
    "data": (lambda c: _objects(c.data) * _samples(c.data) if c.data.kind == "synthetic" else 0.0,
             "objects x samples an object"),
    "prior": (lambda c: int(c.prior.iterations) * int(c.prior.batch_size), "f_G iterations x batch"),
    "rl": (lambda c: int(c.rl.iterations) * int(c.rl.n_agents) * int(c.rl.max_steps), "iterations x agents x steps"),
    "seg": (lambda c: int(c.seg.epochs) * int(c.data.scenes.train), "epochs x training scenes"),
    "random_masks": (lambda c: int(c.baselines.random_containers.per_scene) * int(c.data.scenes.train),
                     "containers a scene x training scenes"),
}
WORK["joint"] = WORK["rl"]
# the pipeline's work: its stages' estimates (the prior's only where it trains one), seg once a network
WORK["pipeline"] = (lambda c: sum(estimate_seconds(c, s, _quick()) * (int(c.seg.network_seeds) if s == "seg" else 1)
                                  for s in ("data", "rl", "seg") + (() if c.prior.pretrained else ("prior",))),
                    "the sum of its stages' estimates")


def _data(d) -> str:
    if d.kind != "synthetic":
        return f"data={d.name} from {d.root}, at most {int(d.scenes.train)} training scenes"
    pc = d.objects.per_class
    return (f"{_objects(d)} objects ({len(d.categories)} classes x {int(pc.train)}/{int(pc.val)}/{int(pc.test)}), "
            f"{_rooms(d)} rooms of {int(d.rooms.n_points)} points")


def _prior(p, trains: bool) -> str:
    if p.pretrained and not trains:
        return f"the pretrained prior {p.pretrained}"
    return (f"prior {p.kind}: f_R {int(p.orientation.iterations)} iterations, f_G {int(p.iterations)} iterations "
            f"of batch {int(p.batch_size)}")


def _rl(r) -> str:
    return f"{int(r.iterations)} RL iterations of {int(r.n_agents)} agents x up to {int(r.max_steps)} steps"


def _seg(s, d) -> str:
    return (f"{int(s.epochs)} seg epochs over up to {int(d.scenes.train)} scenes, batch {int(s.batch_size)}, "
            f"{int(s.network_seeds)} network(s) a row")


@lru_cache(maxsize=1)
def _quick():
    """experiment=quick's resolved config (read-only), read once a process."""
    from src.core.config import load_config

    return load_config(["experiment=quick"])


def estimate_seconds(cfg, stage: str, quick) -> float:
    """Rough seconds of `stage` under `cfg` on 2 CPU cores: quick's measured time x the ratio of `WORK`
    (`quick`: the resolved experiment=quick config)."""
    work = WORK[stage][0]
    return QUICK_MEASURED[stage][0] * work(cfg) / work(quick)


def _duration(seconds: float) -> str:
    if seconds < 90:
        return f"{seconds:.0f} s"
    if seconds < 90 * 60:
        return f"{seconds / 60:.0f} min"
    return f"{seconds / 3600:.1f} h"


def stage_banner(cfg, stage: str) -> str:
    """One line: `[stage] experiment=NAME: sizes; roughly T on 2 CPU cores (scaled from quick's measured ...)`."""
    parts = {"data": [_data(cfg.data)], "prior": [_prior(cfg.prior, True)], "rl": [_rl(cfg.rl)],
             "joint": [_rl(cfg.rl)], "seg": [_seg(cfg.seg, cfg.data)],
             "random_masks": [f"{int(cfg.baselines.random_containers.per_scene)} random containers a scene"],
             "pipeline": [_data(cfg.data), _prior(cfg.prior, False), _rl(cfg.rl), _seg(cfg.seg, cfg.data)]}[stage]
    rough = _duration(estimate_seconds(cfg, stage, _quick()))
    basis = f"{QUICK_MEASURED[stage][1]}, scaled by {WORK[stage][1]}"
    return f"[{stage}] experiment={cfg.choices.experiment}: {'; '.join(parts)}; roughly {rough} on 2 CPU cores ({basis})"
