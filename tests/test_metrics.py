"""ScanNet instance-segmentation evaluator: hand-computed small cases."""
import math

import numpy as np
import pytest

from src.evaluation.metrics import InstanceEvaluator, format_table

ALL_KEYS = ("AP", "AP50", "AP25", "RC", "RC50", "RC25", "PR", "PR50", "PR25")


def mask(n, *ranges):
    """(N,) bool mask with the given half-open [a, b) point ranges set."""
    m = np.zeros(n, dtype=bool)
    for a, b in ranges:
        m[a:b] = True
    return m


def scene(n, gt_ranges, preds, sem=None):
    """InstanceEvaluator.add arguments (masks, scores, instance, semantic) for one scene.

    gt_ranges: list of (a, b) -> instance ids 1, 2, ...; preds: list of (score, [ranges]).
    """
    inst = np.zeros(n, dtype=np.int64)
    for i, (a, b) in enumerate(gt_ranges):
        inst[a:b] = i + 1
    masks = np.stack([mask(n, *r) for _, r in preds]) if preds else np.zeros((0, n), dtype=bool)
    scores = np.array([s for s, _ in preds], dtype=float)
    semantic = np.ones(n, dtype=np.int64) if sem is None else np.asarray(sem, dtype=np.int64)
    return masks, scores, inst, semantic


def run(*scenes, **kw):
    kw.setdefault("min_points", 1)
    return evaluate(scenes, **kw)


def evaluate(scenes, **kw):
    """One InstanceEvaluator(**kw) fed every scene, as the evaluation stages feed it."""
    ev = InstanceEvaluator(**kw)
    for s in scenes:
        ev.add(*s)
    return ev.compute()


def test_perfect_predictions():
    res = run(scene(30, [(0, 10), (10, 20)], [(0.9, [(0, 10)]), (0.3, [(10, 20)])]))
    for k in ALL_KEYS:
        assert res[k] == pytest.approx(1.0), k
    assert res["num_gt"] == 2 and res["num_pred"] == 2
    assert set(res["per_threshold"]) == {0.25, 0.5, 0.55, 0.6, 0.65, 0.7, 0.75, 0.8, 0.85, 0.9}


def test_no_predictions_is_zero_and_no_gt_is_nan():
    res = run(scene(20, [(0, 10)], []))
    for k in ALL_KEYS:
        assert res[k] == 0.0, k
    res = run(scene(20, [], [(0.9, [(0, 10)])]))
    for k in ALL_KEYS:
        assert math.isnan(res[k]), k
    assert math.isnan(InstanceEvaluator().compute()["AP"])  # nothing added at all


def test_duplicate_prediction_is_false_positive():
    # Points (ascending score): 0.8 -> P=1/2, R=1; 0.9 -> P=1, R=1; artificial P=1, R=0.
    # Padded recall [1, 1, 1, 0, 0] -> widths [0, .5, .5]; AP = .5*0 + 1*.5 + 1*.5 = 1.
    res = run(scene(20, [(0, 10)], [(0.9, [(0, 10)]), (0.8, [(0, 10)])]))
    assert res["AP50"] == pytest.approx(1.0) and res["AP"] == pytest.approx(1.0)
    assert res["RC"] == 1.0 and res["PR"] == 0.5 and res["PR50"] == 0.5
    # Higher-scored duplicate listed second: the GT keeps the max score as TP, 0.8 is still the FP.
    res2 = run(scene(20, [(0, 10)], [(0.8, [(0, 10)]), (0.9, [(0, 10)])]))
    assert res2["AP50"] == pytest.approx(1.0) and res2["PR50"] == 0.5


def test_duplicate_above_fp_lowers_ap():
    # FP (0.9, IoU 0.2 with the GT, no void) above the TP (0.7): points 0.7 -> P=.5,R=1; 0.9 -> P=0,R=0.
    # Padded recall [1, 1, 0, 0, 0] -> widths [.5, .5, 0]; AP = .5*.5 = .25.
    res = run(scene(10, [(0, 10)], [(0.9, [(0, 2)]), (0.7, [(0, 10)])]))
    assert res["AP"] == pytest.approx(0.25) and res["AP25"] == pytest.approx(0.25)
    assert res["RC"] == 1.0 and res["PR"] == 0.5


def test_two_gts_ranked_hand_computed():
    # FP 0.9 (touches both GTs, IoU 2/12), TP 0.8 on A, TP 0.7 on B. Ascending points:
    # 0.7 -> P=2/3,R=1; 0.8 -> P=1/2,R=1/2; 0.9 -> P=0,R=0; artificial P=1,R=0.
    # Padded recall [1, 1, .5, 0, 0, 0] -> widths [.25, .5, .25, 0]; AP = 2/3*.25 + .5*.5 = 5/12.
    s = scene(20, [(0, 10), (10, 20)], [(0.9, [(0, 2), (10, 12)]), (0.8, [(0, 10)]), (0.7, [(10, 20)])])
    res = run(s)
    for k in ("AP", "AP50", "AP25"):
        assert res[k] == pytest.approx(5 / 12), k
    assert res["RC"] == 1.0 and res["PR"] == pytest.approx(2 / 3)


def test_iou_strictness():
    res = run(scene(10, [(0, 10)], [(0.9, [(0, 5)])]))  # IoU exactly 5/10
    per = res["per_threshold"]
    assert per[0.5]["rc"] == 0.0 and per[0.5]["ap"] == 0.0 and per[0.5]["pr"] == 0.0
    assert per[0.25]["rc"] == 1.0 and per[0.25]["ap"] == pytest.approx(1.0)
    assert res["AP50"] == 0.0 and res["AP25"] == pytest.approx(1.0) and res["RC"] == 0.0


def test_prediction_on_void_is_ignored():
    # Instance 0 is background (void) in class-agnostic mode.
    res = run(scene(40, [(0, 10)], [(0.9, [(0, 10)]), (0.95, [(10, 30)])]))
    assert res["PR"] == 1.0 and res["AP"] == pytest.approx(1.0)
    # 10 of 12 points void (5/6): ignored while 5/6 > thr, a FP at thr 0.85 and 0.9 (5/6 <= thr).
    res = run(scene(40, [(0, 10)], [(0.9, [(0, 10)]), (0.95, [(8, 20)])]))
    per = res["per_threshold"]
    assert per[0.5]["pr"] == 1.0 and per[0.8]["pr"] == 1.0
    assert per[0.85]["pr"] == 0.5 and per[0.9]["pr"] == 0.5
    # An instance labelled with a void semantic (e.g. wall) counts as void, not as GT.
    sem = np.r_[np.ones(10), np.full(30, 2)]
    s = scene(40, [(0, 10), (10, 40)], [(0.9, [(0, 10)]), (0.95, [(10, 40)])], sem=sem)
    res = run(s, void_semantic_ids=[2])
    assert res["num_gt"] == 1 and res["PR"] == 1.0 and res["AP"] == pytest.approx(1.0)
    assert run(s)["num_gt"] == 2


def test_min_points():
    # GT A: 10 points; GT B: 3 points (ignored at min_points=5); pred on B alone: 3 points (dropped).
    gts = [(0, 10), (10, 13)]
    preds = [(0.9, [(0, 10)]), (0.95, [(10, 13)])]
    res = run(scene(30, gts, preds), min_points=5)
    assert res["num_gt"] == 1 and res["num_pred"] == 1 and res["PR"] == 1.0 and res["AP"] == pytest.approx(1.0)
    # 6-point pred on the small GT + background: all of it ignored -> not a FP.
    res = run(scene(30, gts, [(0.9, [(0, 10)]), (0.95, [(10, 16)])]), min_points=5)
    assert res["num_pred"] == 2 and res["PR"] == 1.0
    # 6 points: 2 on A, 3 on small B, 1 background -> ignored fraction 4/6: ignored up to thr 0.65,
    # a FP from 0.7 on (4/6 <= thr). At 0.25 it matches small B (IoU 3/6) and is ignored as a match.
    per = run(scene(30, gts, [(0.9, [(0, 10)]), (0.95, [(8, 14)])]), min_points=5)["per_threshold"]
    assert per[0.25]["pr"] == 1.0 and per[0.5]["pr"] == 1.0 and per[0.65]["pr"] == 1.0
    assert per[0.7]["pr"] == 0.5 and per[0.9]["pr"] == 0.5
    # Without the size filter both GT count.
    assert run(scene(30, gts, preds))["num_gt"] == 2


def test_chair_mode():
    chair, table = 5, 7
    sem = np.r_[np.full(10, chair), np.full(10, table), np.full(10, chair), np.zeros(10)]
    gts = [(0, 10), (10, 20), (20, 30)]
    preds = [(0.9, [(0, 10)]), (0.95, [(10, 20)]), (0.5, [(20, 30)])]
    res = run(scene(40, gts, preds, sem=sem), class_ids=[chair])
    assert res["num_gt"] == 2
    for k in ALL_KEYS:  # the table prediction is ignored, not a FP; both chairs found
        assert res[k] == pytest.approx(1.0), k
    # Class-agnostic: the table is a GT too and all three predictions are TPs.
    res = run(scene(40, gts, preds, sem=sem))
    assert res["num_gt"] == 3 and res["AP"] == pytest.approx(1.0)
    # A chair prediction that misses: a FP in chair mode.
    res = run(scene(40, gts, [(0.9, [(0, 10)]), (0.8, [(20, 22)])], sem=sem), class_ids=[chair])
    assert res["RC"] == 0.5 and res["PR"] == 0.5


def test_multi_scene_pooling():
    # Scene 1: TP 0.9 (AP 1). Scene 2: FP 0.8 (IoU 0.2), TP 0.7 (AP .25 alone): per-scene mean .625.
    # Pooled ascending: 0.7 -> P=2/3,R=1; 0.8 -> P=1/2,R=1/2; 0.9 -> P=1,R=1/2; artificial P=1,R=0.
    # Padded recall [1, 1, .5, .5, 0, 0] -> widths [.25]*4; AP = (2/3 + 1/2 + 1 + 1)/4 = 19/24.
    s1 = scene(10, [(0, 10)], [(0.9, [(0, 10)])])
    s2 = scene(10, [(0, 10)], [(0.8, [(0, 2)]), (0.7, [(0, 10)])])
    assert run(s1)["AP"] == pytest.approx(1.0) and run(s2)["AP"] == pytest.approx(0.25)
    res = run(s1, s2)
    assert res["AP"] == pytest.approx(19 / 24) and res["AP50"] == pytest.approx(19 / 24)
    assert res["RC"] == 1.0 and res["PR"] == pytest.approx(2 / 3)
    assert res["num_gt"] == 2 and res["num_pred"] == 3
    # Same result when added one by one.
    ev = InstanceEvaluator(min_points=1)
    for s in (s1, s2):
        ev.add(*s)
    assert ev.compute()["AP"] == pytest.approx(19 / 24)


def test_default_min_points_is_100():
    s = scene(300, [(0, 150), (150, 200)], [(0.9, [(0, 150)]), (0.8, [(150, 200)])])
    res = evaluate([s])
    assert res["num_gt"] == 1 and res["num_pred"] == 1 and res["AP"] == pytest.approx(1.0)


def test_input_validation():
    ev = InstanceEvaluator(min_points=1)
    inst, sem = np.array([1, 1, 0]), np.array([1, 1, 0])
    good = np.array([[True, True, False]])
    with pytest.raises(ValueError, match="pred_masks"):
        ev.add(np.ones((1, 4), dtype=bool), [0.5], inst, sem)
    with pytest.raises(ValueError, match="pred_masks"):
        ev.add(np.ones(3, dtype=bool), [0.5], inst, sem)
    with pytest.raises(ValueError, match="pred_scores"):
        ev.add(good, [0.5, 0.2], inst, sem)
    with pytest.raises(ValueError, match="NaN"):
        ev.add(good, [float("nan")], inst, sem)
    with pytest.raises(ValueError, match="gt_semantic"):
        ev.add(good, [0.5], inst, sem[:2])
    with pytest.raises(ValueError, match="gt_instance"):
        ev.add(good, [0.5], inst[None], sem)
    with pytest.raises(ValueError, match="boolean"):
        ev.add(good * 0.7, [0.5], inst, sem)
    ev.add(good.astype(np.int64), [0.5], inst, sem)  # 0/1 integers are accepted
    ev.add(np.zeros(0, dtype=bool), np.zeros(0), np.zeros(3, dtype=np.int64), sem)  # empty = no predictions
    assert ev.compute()["AP"] == pytest.approx(1.0)


def test_format_table():
    ours = run(scene(30, [(0, 10), (10, 20)], [(0.9, [(0, 10)]), (0.8, [(0, 2), (10, 12)])]))
    table = format_table({"GrabS": ours, "Empty": run(scene(20, [], []))})
    lines = table.splitlines()
    assert lines[0] == "| Method | AP | AP50 | AP25 | RC | RC50 | RC25 | PR | PR50 | PR25 |"
    assert lines[2].startswith("| GrabS | ") and "| 50.0 |" in lines[2]  # RC = 1/2, PR = 1/2
    assert f"{100 * ours['AP']:.1f}" in lines[2]
    assert lines[3] == "| Empty | " + " | ".join(["-"] * 9) + " |"
    assert format_table({"m": ours}, columns=("AP50",)).splitlines()[2] == f"| m | {100 * ours['AP50']:.1f} |"
