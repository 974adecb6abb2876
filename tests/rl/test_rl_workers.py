"""RL collection across 2 worker processes (`rl.collector.workers=2`, torchrl's MultiSyncCollector):
the same masks as one process, weights reaching the workers, and an exact resume."""
import numpy as np
import pytest
import torch

from src.core.config import load_config
from src.masks.store import PseudoMaskStore
from policies.build import OBS_KEYS
from src.rl.trainer import RLTrainer

ORACLE = ["prior=oracle", "prior.oracle.coverage=0.5", "prior.oracle.purity=0.0"]


def _trainer(tmp_path, cache, name, *extra, in_process=False):
    cfg = load_config(["experiment=smoke", f"data.cache_dir={cache}", f"run.root={tmp_path}", f"run.name={name}",
                       *ORACLE, "rl.collector.workers=2", *extra])
    trainer = RLTrainer(cfg, tmp_path / name)
    if in_process:    # the single-process reference: the same visits from torchrl's in-process Collector
        trainer.make_collection = lambda first, workers: RLTrainer.make_collection(trainer, first, 1)
    return trainer


def _masks(run_dir):
    store = PseudoMaskStore(run_dir / "pseudo_masks")
    return {s: store.load(s) for s in store.scene_ids()}


def _rows(run_dir, *keys):
    lines = (run_dir / "rl.csv").read_text().splitlines()
    head = lines[0].split(",")
    return [[row.split(",")[head.index(k)] for k in keys] for row in lines[1:]]


def _free_port() -> int:
    """A port p with p + 1 free as well (torch.distributed's store of the DistributedCollector)."""
    import socket

    for _ in range(50):
        with socket.socket() as s:
            s.bind(("localhost", 0))
            port = s.getsockname()[1]
        with socket.socket() as s:
            try:
                s.bind(("localhost", port + 1))
                return port
            except OSError:
                continue
    raise RuntimeError("no two consecutive free ports")


def test_two_workers_write_the_masks_of_one_process(smoke_rooms_cache, tmp_path):
    # 4 visits of 3 rooms: worker 0 shows visits 0 and 2, worker 1 visits 1 and 3; as processes of this
    # host (MultiSyncCollector) and as torch.distributed nodes on the loopback (DistributedCollector)
    runs = {}
    for name, in_process, extra in (("two", False, ()), ("one", True, ()),
                                    ("dist", False, ("rl.collector.backend=distributed",
                                                     f"rl.collector.tcp_port={_free_port()}"))):
        trainer = _trainer(tmp_path, smoke_rooms_cache, name, "policy=random", "rl.iterations=4", *extra,
                           in_process=in_process)
        summary = trainer.train()
        assert summary["iterations"] == 4
        runs[name] = tmp_path / name
    keys = ("step", "scene", "mean_reward", "positives", "buffer_masks")
    one = _masks(runs["one"])
    assert sum(len(m[1]) for m in one.values()) > 0
    for name in ("two", "dist"):
        assert _rows(runs[name], *keys) == _rows(runs["one"], *keys), name
        got = _masks(runs[name])
        assert sorted(got) == sorted(one), name
        for scene in one:                      # none lost, none duplicated, merged alike
            np.testing.assert_array_equal(got[scene][0], one[scene][0])
            np.testing.assert_array_equal(got[scene][1], one[scene][1])


def _logits(trainer, visit, rollout):
    """The trainer's own actor on a rollout's observations (its scene shown first) -> move logits."""
    assert int(rollout["visit"][0, 0]) == visit
    trainer.feed.show(rollout)
    with torch.no_grad():
        return trainer.actor.get_dist_params(rollout.select(*OBS_KEYS).clone())["params", "move", "logits"]


@pytest.mark.parametrize("backend", ["process", "distributed"])
def test_the_workers_act_with_the_trainers_latest_weights(smoke_rooms_cache, tmp_path, backend):
    trainer = _trainer(tmp_path, smoke_rooms_cache, "sync", "policy=pointnet", "rl.iterations=4",
                       f"rl.collector.backend={backend}",
                       f"rl.collector.tcp_port={_free_port()}")
    collection = trainer.make_collection(0, 2)
    try:
        first = collection.next_batch()
        assert [v for v, _ in first] == [0, 1]
        torch.manual_seed(0)
        with torch.no_grad():                     # as if PPO had moved every weight
            for p in trainer.actor.parameters():
                p.add_(0.5 * torch.randn_like(p))
        collection.sync_weights()
        second = collection.next_batch()
    finally:
        collection.close()
    assert [v for v, _ in second] == [2, 3]
    for visit, rollout in second:                 # the workers drew from the new weights ...
        torch.testing.assert_close(rollout["params", "move", "logits"], _logits(trainer, visit, rollout))
    for visit, rollout in first:                  # ... which the first batch had not seen
        assert not torch.allclose(rollout["params", "move", "logits"], _logits(trainer, visit, rollout))
    trainer.buffer.close()


def test_a_run_with_workers_resumes_exactly(smoke_rooms_cache, tmp_path):
    args = ("policy=pointnet", "rl.checkpoint_every=2")
    whole = _trainer(tmp_path, smoke_rooms_cache, "whole", *args, "rl.iterations=4", in_process=True)
    whole.train()
    _trainer(tmp_path, smoke_rooms_cache, "split", *args, "rl.iterations=2", in_process=True).train()
    resumed = _trainer(tmp_path, smoke_rooms_cache, "split", *args, "rl.iterations=4", in_process=True)
    resumed.train()
    for key, value in whole.actor.state_dict().items():
        torch.testing.assert_close(resumed.actor.state_dict()[key], value, rtol=0, atol=0)
    assert _rows(tmp_path / "split", "mean_reward") == _rows(tmp_path / "whole", "mean_reward")


def test_unknown_backend_or_missing_submitit_is_a_one_line_error(smoke_rooms_cache, tmp_path):
    from src.core.errors import GrabsError

    for extra, message in ((("rl.collector.backend=mpi",), "rl.collector.backend must be one of process, distributed"),
                           (("rl.collector.backend=distributed", "rl.collector.launcher=slurm"),
                            "rl.collector.launcher must be one of mp, submitit")):
        trainer = _trainer(tmp_path, smoke_rooms_cache, extra[-1].split("=")[1], *extra)
        with pytest.raises(GrabsError, match=message):
            trainer.make_collection(0, 2)
        trainer.buffer.close()


def test_a_shared_priors_service_gives_the_workers_own_verdicts(smoke_rooms_cache, tmp_path):
    """rl.collector.priors=shared: the trainer serves the prior over torch.distributed.rpc; the
    same rows and masks as with a service in each worker."""
    from pathlib import Path

    fixture = Path(__file__).resolve().parents[1] / "fixtures" / "quick_prior.pt"
    LENIENT = ["data.chamfer_threshold=0.3", "prior.objectness.min_candidate_points=10"]   # some verdicts positive
    runs = {}
    for priors in ("local", "shared"):
        cfg = load_config(["experiment=smoke", f"data.cache_dir={smoke_rooms_cache}", f"run.root={tmp_path}",
                           f"run.name={priors}", f"rl.prior_checkpoint={fixture}", "policy=random",
                           "rl.collector.workers=2", f"rl.collector.priors={priors}",
                           f"rl.collector.priors_port={_free_port()}", *LENIENT])
        RLTrainer(cfg, tmp_path / priors).train()
        runs[priors] = tmp_path / priors
    keys = ("step", "scene", "mean_reward", "success_rate", "positives", "buffer_masks")
    assert _rows(runs["shared"], *keys) == _rows(runs["local"], *keys)
    rewards = [float(r[0]) for r in _rows(runs["local"], "mean_reward")]
    assert any(r > -1.0 for r in rewards)        # positives and negatives both compared
    local, shared = _masks(runs["local"]), _masks(runs["shared"])
    assert sorted(shared) == sorted(local)
    for scene in local:
        np.testing.assert_array_equal(shared[scene][0], local[scene][0])


def test_the_shared_priors_service_stays_on_localhost_unless_the_workers_are_cluster_jobs():
    """Torch RPC carries unauthenticated pickle (docs/safety.md): only SLURM workers on other hosts
    make the trainer reachable beyond this machine."""
    import socket

    from src.rl.collection import priors_host

    assert priors_host(load_config([])) == "localhost"
    assert priors_host(load_config(["rl.collector.backend=distributed", "rl.collector.launcher=mp"])) == "localhost"
    cluster = load_config(["rl.collector.backend=distributed", "rl.collector.launcher=submitit"])
    assert priors_host(cluster) == socket.gethostname()
