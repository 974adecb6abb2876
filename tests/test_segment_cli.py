"""`python -m src.segment`, the ScanNet-format export and `python -m src.evaluate seg --pred --gt`."""
import json
import subprocess
import sys
from segmentation.build import build_model
from types import SimpleNamespace

import numpy as np
import pytest
import torch
import trimesh

from src.core.config import load_config
from src.data.generate import generate_rooms
from src.data.rooms import synthetic_rooms_dir
from src.data.scene import load_scene
from src.core.errors import GrabsError
from src.evaluate import main as evaluate_main
from src.evaluation.metrics import METRIC_COLUMNS, InstanceEvaluator
from src.evaluation.label_ids import AGNOSTIC_LABEL_ID
from src.evaluation.scannet_export import evaluate_prediction_folder, read_scannet_predictions, write_scannet_predictions
from src.segment import main as segment_main
from segmentation.bundle import write_seg_bundle


def write_ply(path, xyz, rgb=None):
    """ASCII point-cloud PLY (x y z [red green blue]), no faces."""
    props = "property float x\nproperty float y\nproperty float z\n"
    if rgb is not None:
        props += "property uchar red\nproperty uchar green\nproperty uchar blue\n"
    rows = [" ".join(map(str, p)) + ("" if rgb is None else " " + " ".join(map(str, c)))
            for p, c in zip(xyz.tolist(), (rgb if rgb is not None else xyz).tolist())]
    path.write_text(f"ply\nformat ascii 1.0\nelement vertex {len(xyz)}\n{props}end_header\n" + "\n".join(rows) + "\n")


@pytest.fixture(scope="module")
def env(tmp_path_factory):
    """Two smoke test rooms, an untrained model bundle (it predicts a few large masks) and one
    segment run over the rooms' folder, a plain .ply and three bad inputs."""
    root = tmp_path_factory.mktemp("segcli")
    cfg = load_config(["experiment=smoke", f"data.cache_dir={root / 'cache'}"])
    rooms = generate_rooms(cfg.data, 0, "test", 2, synthetic_rooms_dir(cfg.data, 0), progress=False)
    torch.manual_seed(0)
    ckpt = write_seg_bundle(root / "seg.pt", cfg, build_model(cfg.seg, cfg.data), "gt")
    pts = load_scene(rooms[0]).points[:1500]
    write_ply(root / "scan0_vh_clean_2.ply", pts, np.full((len(pts), 3), 100))
    write_ply(root / "plain.ply", pts[:800])  # xyz only
    np.savez(root / "points_only.npz", points=pts[:900])  # a scan to segment: no labels
    scene = dict(np.load(rooms[0]))
    scene["points"] = scene["points"].copy()
    scene["points"][5] = np.nan
    np.savez(root / "nan_room.npz", **scene)
    (root / "corrupt.npz").write_bytes(b"not a zip")
    out = root / "out"
    code = segment_main([str(rooms[0].parent), str(root / "scan0_vh_clean_2.ply"), str(root / "plain.ply"),
                         str(root / "points_only.npz"), str(root / "nan_room.npz"),
                         str(root / "corrupt.npz"), str(root / "missing.npz"), "--ckpt", str(ckpt),
                         "--out", str(out), "--format", "scannet", "--no-progress"])
    return SimpleNamespace(root=root, cfg=cfg, rooms=rooms, ckpt=ckpt, out=out, code=code, gt_dir=rooms[0].parent)


def test_segment_writes_outputs_and_skips_bad_inputs(env):
    assert env.code == 1  # three bad inputs
    ids = [r.stem for r in env.rooms] + ["scan0", "plain", "points_only"]
    for sid in ids:
        for ext in ("npz", "ply", "png"):
            assert (env.out / f"{sid}.{ext}").is_file(), f"{sid}.{ext}"
        with np.load(env.out / f"{sid}.npz") as z:
            masks, scores, points = z["masks"], z["scores"], z["points"]
            assert masks.dtype == bool and masks.shape == (len(scores), len(points)) and int(z["label_id"]) == AGNOSTIC_LABEL_ID
        assert len(scores) > 0 and np.all(scores[:-1] >= scores[1:])
        cloud = trimesh.load(env.out / f"{sid}.ply", process=False)
        assert len(cloud.vertices) == len(points) and np.allclose(cloud.vertices, points)
        grey = (np.asarray(cloud.colors)[:, :3] == 199).all(1)  # BACKGROUND_RGB 0.78 -> 199
        assert np.array_equal(grey, ~masks.any(0))
        vertex = cloud.metadata["_ply_raw"]["vertex"]["data"]        # the PLY's own per-vertex properties
        assert vertex["instance"].dtype == np.int32 and vertex["score"].dtype == np.float32
        instance = np.load(env.out / f"{sid}.npz")["instance"]
        assert np.array_equal(vertex["instance"], instance)
        assert np.array_equal(vertex["score"], np.concatenate([[0], scores])[instance].astype(np.float32))
        lines = (env.out / "scannet" / f"{sid}.txt").read_text().splitlines()
        assert len(lines) == len(scores) and lines[0].startswith(f"predicted_masks/{sid}_0.txt 5 ")
        # the exported files hold exactly the masks and scores of the .npz
        m2, s2, labels = read_scannet_predictions(env.out / "scannet", sid, len(points))
        assert np.array_equal(m2, masks) and np.array_equal(s2, scores.astype(np.float64)) and (labels == 5).all()
    assert len(load_scene(env.rooms[1]).points) == 4000 and len(np.load(env.out / "scan0.npz")["points"]) == 1500
    assert not list(env.out.glob("nan_room*")) and not list(env.out.glob("corrupt*"))


def test_segment_error_lines_and_determinism(env, capfd):
    room = env.rooms[0]
    out = env.root / "again"
    assert segment_main([str(room), str(env.root / "nan_room.npz"), "--ckpt", str(env.ckpt), "--out", str(out),
                         "--no-pictures", "--no-progress"]) == 1
    err = capfd.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "nan_room.npz" in err[0] and "NaN" in err[0]
    with np.load(out / f"{room.stem}.npz") as a, np.load(env.out / f"{room.stem}.npz") as b:
        assert np.array_equal(a["masks"], b["masks"]) and np.array_equal(a["scores"], b["scores"])
    assert segment_main([str(room), "--ckpt", str(env.ckpt), "--out", str(out), "--no-pictures", "--no-progress"]) == 0
    with pytest.raises(GrabsError, match="checkpoint not found"):
        segment_main([str(room), "--ckpt", str(env.root / "nope.pt"), "--out", str(out)])


def _noisy_predictions(scene, rng):
    """GT instances as masks with flipped points, split and spurious masks, one tiny one; random scores."""
    ids = np.unique(scene.instance[scene.instance > 0])
    masks = [scene.instance == i for i in ids]
    masks = [m ^ (rng.random(len(m)) < 0.03) for m in masks]
    big = masks[0].copy()
    half = np.flatnonzero(big)[: big.sum() // 2]
    masks[0][half] = False
    masks.append(np.isin(np.arange(len(big)), half))  # a split
    masks.append(rng.random(len(big)) < 0.1)  # spurious
    masks.append(np.isin(np.arange(len(big)), [1, 2, 3]))  # below min_points
    masks = np.stack(masks)
    return masks, rng.random(len(masks)).astype(np.float32)


def _same(a, b):
    return (np.isnan(a) and np.isnan(b)) or a == b


@pytest.mark.parametrize("chair_id", [None, 1])
def test_round_trip_equals_in_memory(env, tmp_path, chair_id):
    rng = np.random.default_rng(3)
    pred = tmp_path / "pred"
    evaluator = InstanceEvaluator(class_ids=None if chair_id is None else [chair_id], min_points=100,
                                  void_semantic_ids=(0,) if chair_id is None else ())
    for room in env.rooms:
        scene = load_scene(room)
        masks, scores = _noisy_predictions(scene, rng)
        write_scannet_predictions(pred, room.stem, masks, scores, 1)
        evaluator.add(masks, scores, scene.instance, scene.semantic)
    expected = evaluator.compute()
    assert 0 < expected["AP"] < 1 and expected["num_gt"] > 0
    stem = tmp_path / "eval" / "table"
    argv = ["seg", "--pred", str(pred), "--gt", str(env.gt_dir), "--out", str(stem)]
    assert evaluate_main(argv + ([] if chair_id is None else ["--chair-id", str(chair_id)])) == 0
    got = json.loads(stem.with_suffix(".json").read_text())
    for key in (*METRIC_COLUMNS, "num_gt", "num_pred"):
        assert _same(got[key], expected[key]), key
    for thr, vals in expected["per_threshold"].items():
        assert all(_same(got["per_threshold"][str(thr)][k], v) for k, v in vals.items())
    header, row = stem.with_suffix(".csv").read_text().splitlines()
    assert header.split(",") == ["method", *METRIC_COLUMNS, "scenes", "num_gt", "num_pred"]
    assert float(row.split(",")[1]) == pytest.approx(100 * expected["AP"], rel=1e-5)
    assert "| Method | AP | AP50 | AP25 | RC |" in stem.with_suffix(".md").read_text()
    if chair_id is not None:  # --match-labels keeps only predictions labelled with the chair id
        assert evaluate_prediction_folder(pred, env.gt_dir, chair_id + 1, match_labels=True)["num_pred"] == 0


def test_prediction_without_ground_truth(env):
    with pytest.raises(GrabsError, match="3 predicted scene.*no ground truth.*plain, points_only, scan0"):
        evaluate_prediction_folder(env.out / "scannet", env.gt_dir)


def test_reader_errors(tmp_path):
    masks = np.zeros((2, 10), bool)
    masks[0, :4] = masks[1, 5:] = True
    index = write_scannet_predictions(tmp_path, "s", masks, np.array([0.9, 0.5]), 5)
    m, s, labels = read_scannet_predictions(tmp_path, "s", 10)
    assert np.array_equal(m, masks) and s.tolist() == [0.9, 0.5] and labels.tolist() == [5, 5]
    with pytest.raises(GrabsError, match=r"s_0.txt: 10 lines, but the scene has 11 points"):
        read_scannet_predictions(tmp_path, "s", 11)
    mask_file = tmp_path / "predicted_masks" / "s_1.txt"
    mask_file.write_text("0\n" * 9 + "2\n")
    with pytest.raises(GrabsError, match=r"s_1.txt:10: expected 0 or 1, got '2'"):
        read_scannet_predictions(tmp_path, "s", 10)
    mask_file.unlink()
    with pytest.raises(GrabsError, match=r"s.txt:2: mask file not found"):
        read_scannet_predictions(tmp_path, "s", 10)
    for line, what in (("predicted_masks/s_0.txt 5", "expected '<mask file> <label_id> <confidence>'"),
                       ("predicted_masks/s_0.txt chair 0.5", "label_id must be an integer"),
                       ("predicted_masks/s_0.txt 5 nan", "is not finite")):
        index.write_text(line + "\n")
        with pytest.raises(GrabsError, match=what):
            read_scannet_predictions(tmp_path, "s", 10)
    with pytest.raises(GrabsError, match="no predictions for scene t"):
        read_scannet_predictions(tmp_path, "t", 10)
    index.write_text("\n")
    assert read_scannet_predictions(tmp_path, "s", 10)[0].shape == (0, 10)


def test_evaluate_seg_forms(env, tmp_path):
    with pytest.raises(GrabsError, match="exactly one of CHECKPOINT or --pred"):
        evaluate_main(["seg"])
    with pytest.raises(GrabsError, match="exactly one of CHECKPOINT or --pred"):
        evaluate_main(["seg", str(env.ckpt), "--pred", str(tmp_path), "--gt", str(tmp_path)])
    with pytest.raises(GrabsError, match="--pred and --gt go together"):
        evaluate_main(["seg", "--pred", str(tmp_path)])
    # the checkpoint form still works and now writes a CSV too
    stem = tmp_path / "ckpt_eval"
    assert evaluate_main(["seg", str(env.ckpt), "--out", str(stem), "--no-progress"]) == 0
    assert all(stem.with_suffix(e).is_file() for e in (".json", ".md", ".csv"))
    res = subprocess.run([sys.executable, "-m", "src.evaluate", "seg", "--gt", str(tmp_path)],
                         capture_output=True, text=True)
    assert res.returncode == 2 and res.stderr.count("\n") == 1 and "--pred and --gt go together" in res.stderr


def test_scannet_folder_segment_and_evaluate(env, tmp_path):
    """A labelled ScanNet scene folder (chair + table) in, chair-mode evaluation of the export out."""
    scene_dir = tmp_path / "scans" / "scene0001_00"
    scene_dir.mkdir(parents=True)
    rng = np.random.default_rng(0)
    pts = np.concatenate([rng.uniform(0, 1, (300, 3)), rng.uniform(0, 0.3, (150, 3)) + 2,
                          rng.uniform(0, 0.3, (150, 3)) + [3, 0, 0]]).astype(np.float32)
    write_ply(scene_dir / "scene0001_00_vh_clean_2.ply", pts, rng.integers(0, 255, (len(pts), 3)))
    segs = np.repeat([0, 1, 2], [300, 150, 150])
    (scene_dir / "scene0001_00_vh_clean_2.0.010000.segs.json").write_text(json.dumps({"segIndices": segs.tolist()}))
    (scene_dir / "scene0001_00.aggregation.json").write_text(json.dumps({"segGroups": [
        {"objectId": 0, "label": "chair", "segments": [1]}, {"objectId": 1, "label": "table", "segments": [2]}]}))
    (tmp_path / "scannetv2-labels.combined.tsv").write_text("raw_category\tnyu40id\tnyu40class\nchair\t5\tchair\n"
                                                             "table\t7\ttable\n")
    out = tmp_path / "out"
    assert segment_main([str(tmp_path), "--ckpt", str(env.ckpt), "--out", str(out), "--format", "scannet",
                         "--no-pictures", "--no-progress"]) == 0
    with np.load(out / "scene0001_00.npz") as z:
        masks, scores = z["masks"], z["scores"]
    evaluator = InstanceEvaluator(class_ids=[5], min_points=100)
    evaluator.add(masks, scores, np.repeat([0, 1, 2], [300, 150, 150]), np.repeat([0, 5, 7], [300, 150, 150]))
    expected = evaluator.compute()
    got = evaluate_prediction_folder(out / "scannet", tmp_path, chair_id=5)
    assert got["num_gt"] == 1 and all(_same(got[k], expected[k]) for k in (*METRIC_COLUMNS, "num_pred"))


def test_the_shipped_model_segments_the_example_room(tmp_path):
    """A visitor's first command: weights/seg_synthetic.pt (the quick pipeline's GrabS model) on
    examples/synthetic_room.npz (a test room: held-out objects), with no training step."""
    from pathlib import Path

    repo = Path(__file__).resolve().parents[1]
    room = repo / "examples" / "synthetic_room.npz"
    code = segment_main([str(room), "--ckpt", str(repo / "weights" / "seg_synthetic.pt"), "--out", str(tmp_path),
                         "--no-progress", "--no-pictures"])
    assert code == 0
    masks, instance = np.load(tmp_path / "synthetic_room.npz")["masks"], load_scene(room).instance
    best = [((masks & (instance == i)).sum(1) / (masks | (instance == i)).sum(1)).max()
            for i in np.unique(instance[instance > 0])]
    assert len(best) == 4 and all(iou >= 0.5 for iou in best)     # every object is found
    # the paper's post-processing through the flags (they replace the bundle's, the quick one): other
    # masks, the objects still located (at 0.5 the branch's masks are under-confident: weights/README.md)
    code = segment_main([str(room), "--ckpt", str(repo / "weights" / "seg_synthetic.pt"), "--out", str(tmp_path / "q"),
                         "--no-progress", "--no-pictures", "--mask-threshold", "0.5", "--piece-gap", "null",
                         "--nms-iou", "null"])
    paper = np.load(tmp_path / "q" / "synthetic_room.npz")["masks"]
    paper_best = [((paper & (instance == i)).sum(1) / (paper | (instance == i)).sum(1)).max()
                  for i in np.unique(instance[instance > 0])]
    assert code == 0 and not (paper.shape == masks.shape and np.array_equal(paper, masks))
    assert all(iou >= 0.25 for iou in paper_best) and sum(iou >= 0.5 for iou in paper_best) >= 3
    with pytest.raises(GrabsError, match=r"--piece-gap 'wide' is not a number: expects a finite number > 1, or null"):
        segment_main([str(room), "--ckpt", str(repo / "weights" / "seg_synthetic.pt"), "--out", str(tmp_path / "b"),
                      "--piece-gap", "wide"])
