"""Real-format loaders on small fixtures written here in the datasets' own formats."""
import json

import numpy as np
import pytest
import trimesh

from src.data.loaders import load_any_scene
from src.data.loaders.s3dis import list_s3dis_rooms, load_s3dis_room
from src.data.loaders.scannet import list_scannet_scenes, load_scannet_scene, read_label_map
from src.data.loaders.shapenet import SHAPENET_SYNSETS, ShapeNetObjects, load_shapenet_mesh
from src.core.errors import GrabsError


def write_scannet_ply(path, xyz, rgb, faces):
    """Binary little-endian PLY as in ScanNet's _vh_clean_2.ply (x y z red green blue alpha + faces)."""
    header = ("ply\nformat binary_little_endian 1.0\n"
              f"element vertex {len(xyz)}\nproperty float x\nproperty float y\nproperty float z\n"
              "property uchar red\nproperty uchar green\nproperty uchar blue\nproperty uchar alpha\n"
              f"element face {len(faces)}\nproperty list uchar int vertex_indices\nend_header\n")
    vert = np.zeros(len(xyz), dtype=[("x", "<f4"), ("y", "<f4"), ("z", "<f4"), ("r", "u1"), ("g", "u1"), ("b", "u1"), ("a", "u1")])
    vert["x"], vert["y"], vert["z"] = xyz.T
    vert["r"], vert["g"], vert["b"] = rgb.T
    vert["a"] = 255
    face = np.zeros(len(faces), dtype=[("n", "u1"), ("i", "<i4", (3,))])
    face["n"], face["i"] = 3, faces
    with open(path, "wb") as fh:
        fh.write(header.encode("ascii"))
        fh.write(vert.tobytes())
        fh.write(face.tobytes())


@pytest.fixture
def scannet_root(tmp_path):
    rng = np.random.default_rng(0)
    scene = tmp_path / "scans" / "scene0000_00"
    scene.mkdir(parents=True)
    n = 40
    xyz = rng.uniform(0, 3, size=(n, 3)).astype(np.float32)
    rgb = rng.integers(0, 256, size=(n, 3)).astype(np.uint8)
    faces = np.stack([np.arange(0, n - 2), np.arange(1, n - 1), np.arange(2, n)], axis=1)
    write_scannet_ply(scene / "scene0000_00_vh_clean_2.ply", xyz, rgb, faces)
    seg = (np.arange(n) // 5).tolist()  # 8 superpoints of 5 vertices
    (scene / "scene0000_00_vh_clean_2.0.010000.segs.json").write_text(json.dumps({"sceneId": "scene0000_00", "segIndices": seg}))
    groups = [{"id": 0, "objectId": 0, "label": "office chair", "segments": [0, 1]},
              {"id": 1, "objectId": 1, "label": "table", "segments": [3]},
              {"id": 2, "objectId": 2, "label": "wall", "segments": [6, 7]}]
    (scene / "scene0000_00.aggregation.json").write_text(json.dumps({"sceneId": "scene0000_00", "segGroups": groups}))
    (tmp_path / "scannetv2-labels.combined.tsv").write_text(
        "id\traw_category\tcategory\tcount\tnyu40id\teigen13id\tnyuClass\tnyu40class\n"
        "1\twall\twall\t1\t1\t12\twall\twall\n"
        "2\toffice chair\tchair\t1\t5\t4\tchair\tchair\n"
        "3\ttable\ttable\t1\t7\t10\ttable\ttable\n")
    return tmp_path, xyz, rgb


def test_scannet_scene(scannet_root):
    root, xyz, rgb = scannet_root
    [scene_dir] = list_scannet_scenes(root)
    scene = load_scannet_scene(scene_dir, root / "scannetv2-labels.combined.tsv")
    assert np.allclose(scene.points, xyz)  # vertex order kept (superpoints index vertices)
    assert np.allclose(scene.colors, rgb / 255.0)
    assert np.array_equal(scene.superpoints, np.arange(40) // 5)
    assert (scene.instance[:10] == 1).all() and (scene.semantic[:10] == 5).all()  # chair = NYU40 5
    assert (scene.instance[15:20] == 2).all() and (scene.semantic[15:20] == 7).all()
    assert (scene.instance[30:] == 3).all() and (scene.semantic[30:] == 1).all()
    assert (scene.instance[10:15] == 0).all() and (scene.instance[20:30] == 0).all()
    assert scene.class_names[5] == "chair"
    assert load_any_scene(scene_dir / "scene0000_00_vh_clean_2.ply", root / "scannetv2-labels.combined.tsv").num_points == 40


def test_scannet_bad_inputs(scannet_root):
    root, _, _ = scannet_root
    scene_dir = root / "scans" / "scene0000_00"
    tsv = root / "scannetv2-labels.combined.tsv"
    with pytest.raises(GrabsError, match="scene folder not found"):
        load_scannet_scene(root / "scans" / "scene9999_00", tsv)
    with pytest.raises(GrabsError, match="label map not found"):
        read_label_map(root / "missing.tsv")
    segs = scene_dir / "scene0000_00_vh_clean_2.0.010000.segs.json"
    good = segs.read_text()
    segs.write_text(good[:-10])
    with pytest.raises(GrabsError, match="malformed JSON"):
        load_scannet_scene(scene_dir, tsv)
    segs.write_text(json.dumps({"segIndices": [0, 1, 2]}))
    with pytest.raises(GrabsError, match="3 entries for 40 vertices"):
        load_scannet_scene(scene_dir, tsv)
    segs.write_text(good)
    ply = scene_dir / "scene0000_00_vh_clean_2.ply"
    ply.write_bytes(b"ply\nformat binary_little_endian 1.0\nelement vertex 40\nproperty float x\nend_header\n\x00\x01")
    with pytest.raises(GrabsError, match="malformed PLY"):
        load_scannet_scene(scene_dir, tsv)
    ply.write_text("garbage")
    with pytest.raises(GrabsError, match="malformed PLY"):
        load_scannet_scene(scene_dir, tsv)
    with pytest.raises(GrabsError, match="no scans/ folder"):
        list_scannet_scenes(root / "scans")


def _write_s3dis(root, classes):
    room = root / "Area_1" / "office_1" / "Annotations"
    room.mkdir(parents=True)
    rng = np.random.default_rng(1)
    for k, cls in enumerate(classes):
        pts = np.concatenate([rng.uniform(0, 2, (12, 3)), rng.integers(0, 256, (12, 3))], axis=1)
        np.savetxt(room / f"{cls}_{k + 1}.txt", pts, fmt="%.3f %.3f %.3f %d %d %d")
    return room.parent


def test_s3dis_room(tmp_path):
    room = _write_s3dis(tmp_path, ["chair", "floor", "stairs"])
    scene = load_s3dis_room(room)
    assert scene.num_points == 36 and scene.scene_id == "Area_1_office_1"
    assert sorted(np.unique(scene.semantic).tolist()) == [2, 9, 13]  # floor, chair (9), stairs -> clutter
    assert len(np.unique(scene.instance)) == 3 and scene.colors.max() <= 1.0
    assert list_s3dis_rooms(tmp_path, areas=[1]) == [room]
    with pytest.raises(GrabsError, match="area not found"):
        list_s3dis_rooms(tmp_path, areas=[2])


def test_s3dis_bad_inputs(tmp_path):
    room = _write_s3dis(tmp_path / "a", ["chair", "spaceship"])
    with pytest.raises(GrabsError, match="unknown S3DIS category 'spaceship'"):
        load_s3dis_room(room)
    room = _write_s3dis(tmp_path / "b", ["chair"])
    (room / "Annotations" / "chair_1.txt").write_text("1 2 3 4 5 6\n1 2 x 4 5 6\n")
    with pytest.raises(GrabsError, match="malformed line"):
        load_s3dis_room(room)
    (room / "Annotations" / "chair_1.txt").write_text("1 2 nan 4 5 6\n")
    with pytest.raises(GrabsError, match="NaN"):
        load_s3dis_room(room)
    (room / "Annotations" / "chair_1.txt").write_text("")
    with pytest.raises(GrabsError, match="no points"):
        load_s3dis_room(room)


def test_shapenet_objects(tmp_path):
    for i in range(10):
        folder = tmp_path / SHAPENET_SYNSETS["chair"] / f"model{i:02d}" / "models"
        folder.mkdir(parents=True)
        mesh = trimesh.creation.box(extents=(0.5, 0.2 + 0.01 * i, 0.3))  # y-up: 0.2 is the height
        mesh.export(folder / "model_normalized.obj")
    objects = ShapeNetObjects(tmp_path, ["chair"], seed=0)
    splits = {s: objects.paths("chair", s) for s in ("train", "val", "test")}
    assert [len(v) for v in splits.values()] == [8, 1, 1]
    assert not set(splits["train"]) & set(splits["test"])
    shape = objects.shape("chair", "test", 0)
    pts, nrm = shape.sample_surface(2000, np.random.default_rng(0))
    extent = pts.max(0) - pts.min(0)
    assert extent.max() == pytest.approx(1.0, abs=1e-3) and extent[2] < extent[0]  # z-up: height is smallest
    assert np.abs(shape.sdf(pts)).max() < 1e-4
    assert shape.sdf(np.zeros((1, 3)))[0] < 0 and shape.sdf(np.array([[0.0, 0.0, 0.9]]))[0] > 0
    with pytest.raises(GrabsError, match="index 5 is out of range"):
        objects.shape("chair", "test", 5)


def test_shapenet_bad_inputs(tmp_path):
    with pytest.raises(GrabsError, match="ShapeNet root not found"):
        ShapeNetObjects(tmp_path / "nope", ["chair"])
    with pytest.raises(GrabsError, match="no models under"):
        ShapeNetObjects(tmp_path, ["chair"])
    with pytest.raises(GrabsError, match="unknown ShapeNet category 'spoon'"):
        ShapeNetObjects(tmp_path, ["spoon"])
    bad = tmp_path / "bad.obj"
    bad.write_text("v 0 0 0\nv 1 0 0\n")
    with pytest.raises(GrabsError, match="no faces|cannot parse"):
        load_shapenet_mesh(bad, "chair")
    with pytest.raises(GrabsError, match="not found"):
        load_shapenet_mesh(tmp_path / "missing.obj", "chair")


def test_load_any_scene_rejects_unknown(tmp_path):
    with pytest.raises(GrabsError, match="input not found"):
        load_any_scene(tmp_path / "nothing")
    with pytest.raises(GrabsError, match="not a room .npz"):
        load_any_scene(tmp_path)


def test_scenes_from_config(scannet_root, tmp_path):
    from src.core.config import load_config
    from src.data.datasets import iter_scenes

    root, _, _ = scannet_root
    cfg = load_config(["data=scannet", f"data.root={root}"])
    [scene] = list(iter_scenes(cfg.data, "val"))
    assert scene.scene_id == "scene0000_00" and (scene.semantic == 5).sum() == 10
    (root / "scannetv2_val.txt").write_text("scene0707_00\n")
    assert list(iter_scenes(cfg.data, "val")) == []
    _write_s3dis(tmp_path / "s3dis", ["chair", "floor"])
    cfg = load_config(["data=s3dis", f"data.root={tmp_path / 's3dis'}", "data.areas=[1]"])
    assert [s.scene_id for s in iter_scenes(cfg.data, "test")] == ["Area_1_office_1"]
    with pytest.raises(GrabsError, match="data.root is None: set it to your local scannet copy"):
        list(iter_scenes(load_config(["data=scannet"]).data, "val"))
    with pytest.raises(GrabsError, match="no generated train rooms"):
        list(iter_scenes(load_config([f"data.cache_dir={tmp_path / 'empty'}"]).data, "train"))


def test_show_renders_a_scannet_scene(scannet_root, tmp_path):
    import subprocess
    import sys

    root, _, _ = scannet_root
    res = subprocess.run([sys.executable, "-m", "src.data", "show", str(root / "scans" / "scene0000_00"), "--label-map",
                          str(root / "scannetv2-labels.combined.tsv"), "--out", str(tmp_path / "s.png")],
                         capture_output=True, text=True)
    assert res.returncode == 0, res.stderr
    assert (tmp_path / "s.png").exists()


def test_scannet_ply_without_colours(tmp_path):
    import trimesh

    from src.data.loaders.scannet import read_scannet_ply

    trimesh.PointCloud(np.random.default_rng(0).random((20, 3))).export(tmp_path / "plain.ply")
    vertices, colors = read_scannet_ply(tmp_path / "plain.ply")
    assert vertices.shape == (20, 3) and colors is None
