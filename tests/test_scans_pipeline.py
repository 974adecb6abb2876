"""The one command on a folder of scans, at smoke size: discovery, segmentation, every scan segmented, the table."""
import json
import subprocess
import sys

import numpy as np
import pytest

from src.core.config import load_config
from src.data.datasets import iter_scenes
from tests.scan_folders import in_metres, write_ply, write_unlabelled_npz, write_votenet

SMOKE = ["logger=csv", "run.progress=false", "prior.pretrained=tests/fixtures/quick_prior.pt",
         "prior.evaluation.non_objects_per_kind=2", "rl.iterations=2", "rl.n_agents=3", "rl.ppo.epochs=1",
         "rl.ppo.minibatch_size=16", "policy.n_points=128", "policy.feature_dim=16", "policy.trunk_hidden=32",
         "seg.epochs=1", "seg.batch_size=2", "seg.backbone.widths=[8,16]", "seg.backbone.out_dim=16",
         "seg.head.hidden_dim=16", "seg.head.n_heads=2", "seg.head.ffn_dim=32", "seg.head.n_queries=4",
         "seg.head.max_attention_points=256", "data.segmentation.eval_class_ids=[1,2,3,4,5,6]",
         "data.segmentation.chair_class_id=1"]


@pytest.fixture(scope="module")
def scans(tmp_path_factory, smoke_rooms_cache):
    """Three smoke rooms at metre scale: a labelled VoteNet scan, an unlabelled one and an unlabelled .ply."""
    cfg = load_config(["experiment=smoke", f"data.cache_dir={smoke_rooms_cache}"])
    rooms = list(iter_scenes(cfg.data, "train"))
    folder = tmp_path_factory.mktemp("scans")
    write_votenet(folder, in_metres(rooms[0], scene_id="scene0000_00"))
    write_votenet(folder, in_metres(rooms[1], scene_id="scene0001_00"), labels=False)
    write_ply(folder / "office.ply", in_metres(rooms[2]))
    return folder


def _pipeline(tmp_path, scans, *extra):
    args = [sys.executable, "-m", "src.train", "pipeline", "experiment=scans", f"data.root={scans}",
            f"run.root={tmp_path / 'runs'}", f"run.results={tmp_path / 'results'}", *SMOKE, *extra]
    return subprocess.run(args, capture_output=True, text=True, timeout=900, env={"OMP_NUM_THREADS": "1",
                                                                                  "PATH": "/usr/bin:/bin"})


@pytest.mark.slow
def test_one_command_on_a_folder_of_scans(tmp_path, scans):
    run = _pipeline(tmp_path, scans)
    assert run.returncode == 0, run.stderr[-3000:]
    table = json.loads((tmp_path / "results" / "scans" / "table.json").read_text())
    assert sorted(table["rows"]) == ["GrabS (ours)", "Random containers (ablation 3)",
                                     "Shipped synthetic model (no training on these scans)"]
    for row in table["rows"].values():
        assert row["scenes"] == 1                        # only the labelled scan is evaluated
        assert set(row["chair"]) >= {"AP", "AP50", "AP25"}
    assert set(table["timings_seconds"]) == {"prior", "rl", "seg", "random", "seg_random", "eval"}
    segmented = tmp_path / "runs" / "pipeline-scans" / "eval" / "segmented"
    for sid in ("scene0000_00", "scene0001_00", "office"):   # every scan, labelled or not, is segmented
        assert (segmented / f"{sid}.npz").is_file() and (segmented / f"{sid}.png").is_file()
        assert (segmented / "scannet" / f"{sid}.txt").is_file()
    prior = json.loads((tmp_path / "runs" / "pipeline-scans" / "prior" / "stage.json").read_text())["summary"]
    assert 0.0 <= prior["verdict_auc"] <= 1.0
    again = _pipeline(tmp_path, scans)                   # finished stages are skipped
    assert again.returncode == 0 and again.stdout.count("already done") == 6


def test_experiment_scans_chooses_data_scans_unless_told():
    assert load_config(["experiment=scans"]).data.kind == "scans"
    assert load_config(["experiment=scans", "data=npz"]).data.kind == "npz"


def test_scans_pipeline_needs_data_scans(tmp_path):
    from src.core.errors import GrabsError
    from src.stages.scans_pipeline import ScansPipeline

    with pytest.raises(GrabsError, match="data=scans"):
        ScansPipeline(load_config(["experiment=scans", "data=npz"]), tmp_path).run()
