import json
import subprocess
import sys

import numpy as np
import pytest

from src.data.scene import load_scene


def _run(*args, cwd=None):
    return subprocess.run([sys.executable, "-m", *args], capture_output=True, text=True, cwd=cwd)


def test_rooms_cli_is_deterministic_and_cached(tmp_path):
    for out in ("a", "b"):
        res = _run("src.data", "rooms", "--split", "test", "--n", "2", "--out", str(tmp_path / out), "experiment=smoke")
        assert res.returncode == 0, res.stderr
    files = sorted((tmp_path / "a" / "test").glob("*.npz"))
    assert [f.name for f in files] == ["test_00000.npz", "test_00001.npz"]
    for f in files:
        a, b = load_scene(f), load_scene(tmp_path / "b" / "test" / f.name)
        assert np.array_equal(a.points, b.points) and np.array_equal(a.instance, b.instance)
        assert a.points.shape == (4000, 3)  # experiment=smoke room size
    before = [f.stat().st_mtime_ns for f in files]
    assert _run("src.data", "rooms", "--split", "test", "--n", "2", "--out", str(tmp_path / "a"), "experiment=smoke").returncode == 0
    assert [f.stat().st_mtime_ns for f in files] == before  # unchanged parameters: nothing regenerated
    res = _run("src.data", "rooms", "--split", "test", "--n", "1", "--out", str(tmp_path / "a"), "experiment=smoke",
               "data.rooms.n_points=3000")
    assert res.returncode == 0 and load_scene(files[0]).num_points == 3000  # changed: regenerated
    show = _run("src.data", "show", str(files[1]), "--out", str(tmp_path / "room.png"))
    assert show.returncode == 0 and (tmp_path / "room.png").stat().st_size > 10000


def test_objects_cli_and_bad_category(tmp_path):
    res = _run("src.data", "objects", "--n", "1", "--categories", "chair,rifle", "--out", str(tmp_path / "cache"),
               "--picture", str(tmp_path / "objects.png"), "experiment=smoke")
    assert res.returncode == 0, res.stderr
    assert len(list((tmp_path / "cache" / "objects").rglob("*.npz"))) == 2 and (tmp_path / "objects.png").exists()
    bad = _run("src.data", "objects", "--n", "1", "--categories", "lamp", "experiment=smoke")
    assert bad.returncode == 2 and "unknown category 'lamp'" in bad.stderr


def test_train_data_stage(tmp_path):
    res = _run("src.train", "data", "experiment=smoke", f"run.root={tmp_path / 'runs'}", "run.name=r",
               f"data.cache_dir={tmp_path / 'cache'}")
    assert res.returncode == 0, res.stderr
    run = tmp_path / "runs" / "r"
    summary = json.loads((run / "data_summary.json").read_text())
    assert summary["rooms_train"] == 3 and summary["rooms_test"] == 2 and summary["objects"] == 24
    assert (run / "objects.png").exists() and (run / "test_00000.png").exists() and (run / "config.yaml").exists()
    assert (run / "data.csv").read_text().startswith("step,objects,seconds")


@pytest.mark.slow
def test_generated_rooms_are_found_through_the_config(tmp_path):
    from src.core.config import load_config
    from src.data.datasets import iter_scenes

    res = _run("src.train", "data", "experiment=smoke", f"run.root={tmp_path / 'runs'}", "run.name=r",
               f"data.cache_dir={tmp_path / 'cache'}")
    assert res.returncode == 0, res.stderr
    cfg = load_config(["experiment=smoke", f"data.cache_dir={tmp_path / 'cache'}"])
    assert [s.scene_id for s in iter_scenes(cfg.data, "test")] == ["test_00000", "test_00001"]
