"""The line `python -m src.train` prints before a stage starts: the experiment, the sizes it will work
through, and for scale what experiment=quick's same stage measured on the 2-core CPU machine
(docs/pipeline.md: the quick run's stage times)."""
from __future__ import annotations

# experiment=quick's stage on 2 CPU cores, measured (docs/pipeline.md, docs/stage1.md)
QUICK_MEASURED = {
    "data": "quick's 960 objects and 270 rooms took 18 min",
    "prior": "the shipped prior's f_G took 0.7 s an iteration of batch 32 on one thread",
    "rl": "quick's 150 iterations of 10 agents took 9 min",
    "joint": "quick's 150 iterations of 10 agents took 9 min without the joint step",
    "seg": "quick's 24 epochs over 200 rooms took 12 min a network",
    "pipeline": "quick's whole pipeline took 96 min",
    "random_masks": "quick's random containers took 3 min",
}


def _data(d) -> str:
    if d.kind != "synthetic":
        return f"data={d.name} from {d.root}, at most {int(d.scenes.train)} training scenes"
    pc = d.objects.per_class
    objects = len(d.categories) * (int(pc.train) + int(pc.val) + int(pc.test))
    rooms = sum(int(d.scenes[s]) for s in ("train", "val", "test"))
    return (f"{objects} objects ({len(d.categories)} classes x {int(pc.train)}/{int(pc.val)}/{int(pc.test)}), "
            f"{rooms} rooms of {int(d.rooms.n_points)} points")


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


def stage_banner(cfg, stage: str) -> str:
    """One line: `[stage] experiment=NAME: sizes; for scale: a measured quick run`."""
    parts = {"data": [_data(cfg.data)], "prior": [_prior(cfg.prior, True)], "rl": [_rl(cfg.rl)],
             "joint": [_rl(cfg.rl)], "seg": [_seg(cfg.seg, cfg.data)],
             "random_masks": [f"{int(cfg.baselines.random_containers.per_scene)} random containers a scene"],
             "pipeline": [_data(cfg.data), _prior(cfg.prior, False), _rl(cfg.rl), _seg(cfg.seg, cfg.data)]}[stage]
    return (f"[{stage}] experiment={cfg.choices.experiment}: {'; '.join(parts)} "
            f"(for scale, on 2 CPU cores: {QUICK_MEASURED[stage]})")
