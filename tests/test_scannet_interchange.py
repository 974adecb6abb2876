"""ScanNet interchange: the export's label_id is one the official evaluator scores (`--label-id`), and
`evaluate seg --gt` reads the benchmark's ground-truth `<scene>.txt` files (semantic * 1000 + instance)."""
import json
import shutil
from pathlib import Path

import numpy as np
import pytest

from src.core.errors import GrabsError
from src.data.loaders.scannet import read_scannet_gt_txt
from src.data.scannet_ids import SCANNET_INSTANCE_IDS
from src.data.scene import load_scene
from src.evaluate import main as evaluate_main
from src.evaluation.metrics import METRIC_COLUMNS
from src.evaluation.label_ids import AGNOSTIC_LABEL_ID
from src.evaluation.scannet_export import evaluate_prediction_folder, read_scannet_predictions, write_scannet_predictions
from src.segment import main as segment_main

EXAMPLE = Path(__file__).resolve().parents[1] / "examples" / "synthetic_room.npz"


def _predictions(scene, rng):
    """Each GT instance as a mask with 10% of its points dropped, one spurious mask; random scores."""
    masks = [(scene.instance == i) & (rng.random(scene.num_points) > 0.1) for i in np.unique(scene.instance) if i]
    masks.append(rng.random(scene.num_points) < 0.02)
    return np.stack(masks), rng.random(len(masks))


@pytest.fixture
def folders(tmp_path):
    """The example room as a predictions folder, a room-file GT folder and a benchmark .txt GT folder."""
    scene = load_scene(EXAMPLE)
    masks, scores = _predictions(scene, np.random.default_rng(0))
    pred = tmp_path / "pred"
    write_scannet_predictions(pred, "synthetic_room", masks, scores, AGNOSTIC_LABEL_ID)
    (tmp_path / "rooms").mkdir()
    shutil.copy(EXAMPLE, tmp_path / "rooms")
    (tmp_path / "gt_txt").mkdir()
    np.savetxt(tmp_path / "gt_txt" / "synthetic_room.txt", scene.semantic * 1000 + scene.instance, fmt="%d")
    return pred, tmp_path / "rooms", tmp_path / "gt_txt", scene


def test_the_agnostic_label_id_is_scored_by_the_official_evaluator():
    assert AGNOSTIC_LABEL_ID in SCANNET_INSTANCE_IDS and AGNOSTIC_LABEL_ID == 5    # chair, the paper's ScanNet class


def test_gt_txt_reads_instances_and_semantics(folders):
    _, _, gt_txt, scene = folders
    instance, semantic = read_scannet_gt_txt(gt_txt / "synthetic_room.txt")
    assert np.array_equal(semantic, scene.semantic) and np.array_equal(instance > 0, scene.instance > 0)
    pairs = set(zip(instance.tolist(), scene.instance.tolist()))
    assert len(pairs) == len(np.unique(scene.instance))                 # the same partition into instances


@pytest.mark.parametrize("classes", [None, (3, 5)])
def test_gt_txt_evaluates_as_the_room_files(folders, classes):
    pred, rooms, gt_txt, _ = folders
    a = evaluate_prediction_folder(pred, rooms, class_ids=classes)
    b = evaluate_prediction_folder(pred, gt_txt, class_ids=classes)
    assert a["num_gt"] > 0 and all(a[k] == b[k] for k in (*METRIC_COLUMNS, "num_gt", "num_pred"))


def test_evaluate_seg_cli_reads_a_gt_txt_folder(folders, tmp_path):
    pred, rooms, gt_txt, _ = folders
    for gt, stem in ((rooms, tmp_path / "rooms_eval"), (gt_txt, tmp_path / "txt_eval")):
        assert evaluate_main(["seg", "--pred", str(pred), "--gt", str(gt), "--out", str(stem), "--method", "m"]) == 0
    rows = [json.loads((tmp_path / f"{name}_eval.json").read_text()) for name in ("rooms", "txt")]
    assert rows[0] == rows[1] | {"split": rows[0]["split"]}


def test_gt_txt_errors_are_one_line(folders, tmp_path):
    pred, _, gt_txt, scene = folders
    (gt_txt / "synthetic_room.txt").write_text("5001\n5001\nchair\n")
    with pytest.raises(GrabsError, match=r"synthetic_room.txt:3: expected a non-negative integer"):
        evaluate_prediction_folder(pred, gt_txt)
    (gt_txt / "synthetic_room.txt").write_text("5001\n" * 10)
    with pytest.raises(GrabsError, match=f"{scene.num_points} lines, but the scene has 10 points"):
        evaluate_prediction_folder(pred, gt_txt)
    (tmp_path / "empty").mkdir()
    with pytest.raises(GrabsError, match="no ground truth .*<scene>.txt"):
        evaluate_prediction_folder(pred, tmp_path / "empty")


def test_segment_label_id_option(tiny_seg_bundle, tmp_path):
    np.savez(tmp_path / "small.npz", points=load_scene(EXAMPLE).points[:1500])
    out = tmp_path / "out"
    args = [str(tmp_path / "small.npz"), "--ckpt", str(tiny_seg_bundle), "--out", str(out), "--format", "scannet",
            "--no-pictures", "--no-progress"]
    assert segment_main(args) == 0
    assert (read_scannet_predictions(out / "scannet", "small", 1500)[2] == AGNOSTIC_LABEL_ID).all()
    assert segment_main([*args, "--label-id", "39"]) == 0
    masks, _, labels = read_scannet_predictions(out / "scannet", "small", 1500)
    assert len(masks) and (labels == 39).all() and int(np.load(out / "small.npz")["label_id"]) == 39
    with pytest.raises(GrabsError, match="--label-id 1: ScanNet's evaluator scores only 3, 4, 5"):
        segment_main([*args, "--label-id", "1"])
