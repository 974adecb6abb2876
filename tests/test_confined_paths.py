"""Outputs stay where they are told and inputs where they belong: names from data or configs (a
room's scene id, `run.name`, a line of a prediction index) cannot reach a file elsewhere."""
from pathlib import Path

import json

import numpy as np
import pytest

from src.core.errors import GrabsError
from src.data.scene import load_scene
from src.evaluate import main as evaluate_main
from src.evaluation.scannet_export import write_scannet_predictions
from src.train import main as train_main
from tests.conftest import one_line_error

ROOM = Path(__file__).resolve().parents[1] / "examples" / "synthetic_room.npz"


def _room(path, scene_id=None, n=3000):
    """The example room cut to its first `n` points, saved at `path` (with `scene_id` in its meta)."""
    room = load_scene(ROOM)
    meta = {} if scene_id is None else {"scene_id": scene_id}
    path.parent.mkdir(parents=True, exist_ok=True)
    np.savez(path, points=room.points[:n], instance=room.instance[:n], semantic=room.semantic[:n],
             meta=np.array(json.dumps(meta)))
    return room


def test_a_scene_id_cannot_place_a_picture_outside_the_output(tmp_path, capsys):
    _room(tmp_path / "data" / "test" / "r.npz", scene_id="../../../escaped")
    out = tmp_path / "deep" / "er" / "out" / "table"
    err = one_line_error(evaluate_main, ["baseline", "hdbscan", "data=npz", f"data.root={tmp_path / 'data'}",
                                    "--out", str(out), "--no-progress"], capsys)
    assert "scene id '../../../escaped' cannot name a file" in err
    assert not list(tmp_path.rglob("escaped*"))


def test_a_scene_id_cannot_name_export_files_elsewhere(tmp_path):
    with pytest.raises(GrabsError, match=r"scene id '../x' cannot name a file"):
        write_scannet_predictions(tmp_path / "pred", "../x", np.ones((1, 4), bool), np.ones(1), 1)
    assert not (tmp_path / "x.txt").exists()


@pytest.mark.parametrize("name,problem", [("../../x", "leads outside"), ("/tmp/grabs-absolute-run", "is an absolute path"),
                                          (".", "names"), ("a/../..", "leads outside")])
def test_run_name_stays_inside_run_root(tmp_path, capsys, name, problem):
    root = tmp_path / "a" / "runs"
    err = one_line_error(train_main, ["seg", "experiment=smoke", f"run.root={root}", f"run.name={name}"], capsys)
    assert err.startswith(f"error: run.name: {name!r}") and problem in err
    assert not (tmp_path / "x").exists() and not Path("/tmp/grabs-absolute-run").exists()
    assert not root.exists()


def test_a_prediction_index_reads_only_inside_its_folder(tmp_path, capsys):
    room = _room(tmp_path / "gt" / "s.npz")
    n = 3000
    secret = tmp_path / "secret.txt"
    secret.write_text("1\n" * n)              # a file of the right shape outside the prediction folder
    pred = tmp_path / "pred"
    pred.mkdir()
    for line, problem in ((f"{secret} 1 0.9", "is an absolute path"), ("../secret.txt 1 0.9", "leads outside")):
        (pred / "s.txt").write_text(line + "\n")
        err = one_line_error(evaluate_main, ["seg", "--pred", str(pred), "--gt", str(tmp_path / "gt"),
                                        "--out", str(tmp_path / "eval")], capsys)
        assert "s.txt:1: mask file:" in err and problem in err
    assert not (tmp_path / "eval.json").exists() and room.num_points > n


def test_a_scene_id_cannot_place_a_data_stage_picture_outside_the_run(tmp_path, monkeypatch):
    """The data stage draws the first test rooms into its run folder, each named by its scene id."""
    import src.stages.data as data_stage
    from src.core.config import load_config

    cfg = load_config(["experiment=smoke", f"data.cache_dir={tmp_path / 'cache'}", f"run.root={tmp_path / 'runs'}"])
    for name in ("generate_objects", "generate_rooms", "save_object_gallery", "ObjectStore"):
        monkeypatch.setattr(data_stage, name, lambda *a, **k: [])       # the rooms are already there
    _room(data_stage.rooms_dir(cfg) / "test" / "r.npz", scene_id="../escaped")
    run_dir = tmp_path / "runs" / "d"
    run_dir.mkdir(parents=True)
    with pytest.raises(GrabsError, match=r"scene id '../escaped' cannot name a file"):
        data_stage.run_data_stage(cfg, run_dir)
    assert not list(tmp_path.rglob("escaped*"))
