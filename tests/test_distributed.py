"""Data-parallel training under torchrun (gloo, 2 processes on this host): the global batch is
kept, so 2 ranks end with the weights of 1 process; a distributed run resumes; only rank 0 writes."""
import os
import subprocess
import sys

import pytest
import torch

from src.core.config import load_config
from src.core.distributed import SINGLE
from src.stages.prior import train_prior
from src.stages.seg import train_seg


def _seg_args(cache, root, name, epochs):
    # no random attention subsets: each rank would draw its scenes' subsets from its own stream
    return ["experiment=smoke", "seg.targets=gt", "seg.head.max_attention_points=null", "seg.batch_size=2",
            f"seg.epochs={epochs}", f"data.cache_dir={cache}", f"run.root={root}", f"run.name={name}"]


def _torchrun(args, nproc=2):
    env = {**os.environ, "OMP_NUM_THREADS": "1"}
    return subprocess.run([sys.executable, "-m", "torch.distributed.run", "--nproc-per-node", str(nproc),
                           "--standalone", "-m", "src.train", *args], capture_output=True, text=True, env=env,
                          timeout=300)


def _weights(run_dir):
    return torch.load(run_dir / "checkpoints" / "seg_last.pt", weights_only=True)["model"]


def test_seg_on_two_ranks_matches_one_process(smoke_rooms_cache, tmp_path):
    # 3 training rooms in batches of 2: the last batch leaves rank 1 without a scene
    train_seg(load_config(_seg_args(smoke_rooms_cache, tmp_path, "one", 2)), tmp_path / "one")
    out = _torchrun(["seg", *_seg_args(smoke_rooms_cache, tmp_path, "two", 2)])
    assert out.returncode == 0, out.stderr[-2000:]
    assert out.stdout.count("run directory:") == 1                      # rank 0 alone prints and writes
    one, two = _weights(tmp_path / "one"), _weights(tmp_path / "two")
    for key in one:
        torch.testing.assert_close(two[key], one[key], rtol=1e-3, atol=1e-4)
    logs = [(tmp_path / d / "seg.csv").read_text().splitlines() for d in ("one", "two")]
    assert [r.split(",")[0] for r in logs[1]] == ["step", "1", "2"]   # one row per epoch
    loss = [float(log[2].split(",")[log[0].split(",").index("loss")]) for log in logs]
    assert loss[1] == pytest.approx(loss[0], rel=1e-5)                 # the logged loss is the global batch's


def _prior_args(cache, root, name, iterations):
    return ["experiment=smoke", "prior=vae", "prior.orientation.iterations=4", f"prior.iterations={iterations}",
            f"data.cache_dir={cache}", f"run.root={root}", f"run.name={name}"]


def test_prior_on_two_ranks_matches_one_process_and_resumes(tmp_path):
    cache = tmp_path / "cache"
    train_prior(load_config(_prior_args(cache, tmp_path, "one", 4)), tmp_path / "one")
    for iterations in (2, 4):                     # the second start resumes f_G from step 2
        out = _torchrun(["prior", *_prior_args(cache, tmp_path, "two", iterations)])
        assert out.returncode == 0, out.stderr[-2000:]
    assert "generative_resumed_from: 2" in out.stdout
    for stage in ("orientation", "generative"):
        one, two = (torch.load(tmp_path / d / "checkpoints" / f"{stage}.pt", weights_only=True)["model"] for d in ("one", "two"))
        for key in one:
            torch.testing.assert_close(two[key], one[key], rtol=1e-3, atol=1e-4)
    rows = (tmp_path / "two" / "generative.csv").read_text().splitlines()
    assert [r.split(",")[0] for r in rows] == ["step", "1", "2", "3", "4"]
    assert (tmp_path / "two" / "checkpoints" / "prior.pt").exists()


def test_an_uneven_prior_batch_is_refused(tmp_path, monkeypatch):
    from src.core import distributed
    from src.core.errors import GrabsError
    from src.stages.prior import PriorTrainer

    cfg = load_config(_prior_args(tmp_path / "cache", tmp_path, "odd", 2) + ["prior.orientation.batch_size=3"])
    monkeypatch.setattr(distributed, "_current", distributed.Distributed(rank=0, world=2))
    with pytest.raises(GrabsError, match="must be a multiple of the 2 processes"):
        PriorTrainer(cfg, tmp_path / "odd").train_stage("orientation")   # refused before any collective


def test_stages_without_data_parallelism_refuse_torchrun(tmp_path):
    env = {**os.environ, "WORLD_SIZE": "2", "RANK": "0"}
    out = subprocess.run([sys.executable, "-m", "src.train", "rl", "experiment=smoke", f"run.root={tmp_path}"],
                         capture_output=True, text=True, env=env, timeout=120)
    assert out.returncode != 0 and "runs in one process" in out.stderr
    assert len(out.stderr.strip().splitlines()) <= 2


def test_one_process_is_the_identity():
    assert not SINGLE.enabled and SINGLE.is_main and SINGLE.shard([1, 2, 3]) == [1, 2, 3]
    count = torch.tensor(3.0)
    assert SINGLE.global_count(count) is count and SINGLE.mean_over_ranks({"a": 1.0}) == {"a": 1.0}
