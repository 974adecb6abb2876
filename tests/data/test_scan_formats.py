"""Scans without labels are first-class: every format loads, labelled or not, and folders expand to scenes."""
import numpy as np
import pytest

from src.core.config import load_config
from src.core.errors import GrabsError
from src.data.datasets import iter_scenes, scene_sources
from src.data.loaders.scans import expand_sources, load_scan, scan_sources
from src.data.loaders.votenet import load_votenet_scene
from src.data.scene import Scene
from tests.scan_folders import write_ply, write_unlabelled_npz, write_votenet


def _scene(scene_id="scene0000_00", n=300, seed=0):
    rng = np.random.default_rng(seed)
    instance = rng.integers(0, 4, n).astype(np.int32)
    return Scene(scene_id, rng.uniform(0, 3, (n, 3)).astype(np.float32), instance,
                 np.where(instance > 0, 5, 1).astype(np.int32), colors=rng.uniform(0, 1, (n, 3)).astype(np.float32))


def test_votenet_scene_with_and_without_labels(tmp_path):
    scene = _scene()
    loaded = load_votenet_scene(write_votenet(tmp_path / "a", scene))
    assert loaded.scene_id == "scene0000_00"
    np.testing.assert_allclose(loaded.points, scene.points)
    np.testing.assert_allclose(loaded.colors, np.round(scene.colors * 255) / 255, atol=1 / 255)
    np.testing.assert_array_equal(loaded.instance, scene.instance)
    np.testing.assert_array_equal(loaded.semantic, scene.semantic)
    bare = load_votenet_scene(write_votenet(tmp_path / "b", scene, labels=False))
    assert not bare.instance.any() and not bare.semantic.any() and bare.meta["labelled"] is False


def test_votenet_half_labelled_or_malformed_is_one_line(tmp_path):
    path = write_votenet(tmp_path, _scene())
    (tmp_path / "scene0000_00_sem_label.npy").unlink()
    with pytest.raises(GrabsError, match="give both or neither"):
        load_votenet_scene(path)
    np.save(tmp_path / "scene0001_00_vert.npy", np.zeros((5, 4), np.float32))
    with pytest.raises(GrabsError, match=r"expected \(N, 6\)"):
        load_votenet_scene(tmp_path / "scene0001_00_vert.npy")
    (tmp_path / "scene0002_00_vert.npy").write_bytes(b"not numpy")
    with pytest.raises(GrabsError, match="not a readable"):
        load_votenet_scene(tmp_path / "scene0002_00_vert.npy")


def test_a_folder_of_every_format_expands_to_its_scenes(tmp_path):
    write_votenet(tmp_path, _scene("scene0000_00"))
    write_votenet(tmp_path, _scene("scene0001_00", seed=1), labels=False)
    write_unlabelled_npz(tmp_path / "my_room.npz", _scene(seed=2))
    write_ply(tmp_path / "office.ply", _scene(seed=3))
    sources = scan_sources(tmp_path)
    assert list(sources) == ["my_room", "office", "scene0000_00", "scene0001_00"]
    scenes = {sid: load_scan(p) for sid, p in sources.items()}
    assert {sid: s.scene_id for sid, s in scenes.items()} == {sid: sid for sid in sources}
    assert [bool(s.instance.any()) for s in scenes.values()] == [False, False, True, False]
    assert expand_sources([tmp_path]) == list(sources.values())


def test_empty_or_clashing_folders_are_one_line(tmp_path):
    with pytest.raises(GrabsError, match="no scans"):
        scan_sources(tmp_path)
    write_unlabelled_npz(tmp_path / "room.npz", _scene())
    write_ply(tmp_path / "room.ply", _scene())
    with pytest.raises(GrabsError, match="scene id room comes from both"):
        scan_sources(tmp_path)


def test_data_scans_withholds_labels_except_from_the_evaluation(tmp_path):
    write_votenet(tmp_path, _scene("scene0000_00"))
    write_unlabelled_npz(tmp_path / "bare.npz", _scene(seed=1))
    cfg = load_config(["data=scans", f"data.root={tmp_path}"])
    assert [p.name for p in scene_sources(cfg.data, "train")] == ["bare.npz", "scene0000_00_vert.npy"]
    train = list(iter_scenes(cfg.data, "train"))
    assert all(not s.instance.any() and not s.semantic.any() for s in train)
    test = {s.scene_id: s for s in iter_scenes(cfg.data, "test")}
    assert test["scene0000_00"].instance.any() and not test["bare"].instance.any()


def test_data_npz_accepts_rooms_without_labels(tmp_path):
    write_unlabelled_npz(tmp_path / "train" / "scan.npz", _scene())
    cfg = load_config(["data=npz", f"data.root={tmp_path}"])
    (scene,) = iter_scenes(cfg.data, "train")
    assert scene.num_points == 300 and not scene.instance.any()


def test_segment_and_evaluate_read_votenet_folders(tmp_path):
    import subprocess
    import sys

    scans = tmp_path / "scans"
    write_votenet(scans, _scene("scene0000_00", n=2000))
    out = tmp_path / "out"
    seg = subprocess.run([sys.executable, "-m", "src.segment", str(scans), "--ckpt", "weights/seg_synthetic.pt",
                          "--out", str(out), "--format", "scannet", "--no-pictures", "--no-progress"],
                         capture_output=True, text=True, timeout=300)
    assert seg.returncode == 0, seg.stderr[-2000:]
    assert (out / "scene0000_00.npz").is_file() and (out / "scannet" / "scene0000_00.txt").is_file()
    ev = subprocess.run([sys.executable, "-m", "src.evaluate", "seg", "--pred", str(out / "scannet"), "--gt", str(scans),
                         "--classes", "scannet18", "--out", str(tmp_path / "eval")], capture_output=True, text=True,
                        timeout=300)
    assert ev.returncode == 0, ev.stderr[-2000:]
    assert "classes [3, 4, 5, 6" in ev.stdout
    bad = subprocess.run([sys.executable, "-m", "src.evaluate", "seg", "--pred", str(out / "scannet"), "--gt", str(scans),
                          "--classes", "chairs"], capture_output=True, text=True, timeout=300)
    assert bad.returncode == 2 and bad.stderr.strip().count("\n") == 0 and "--classes 'chairs'" in bad.stderr
