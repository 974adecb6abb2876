"""The buffer diagnostic: each positive's kind of error against ground truth, over RL iterations."""
import json

import numpy as np
import pytest

from src.masks.buffer import PseudoMaskBuffer
from src.evaluation.buffer_analysis import KINDS, analyse_buffer, classify_mask, write_buffer_analysis

# 100 background points (0-99), object 1 (100-199), object 2 (200-299)
INSTANCE = np.r_[np.zeros(100, int), np.ones(100, int), np.full(100, 2)]


def _mask(*ranges):
    m = np.zeros(len(INSTANCE), bool)
    for lo, hi in ranges:
        m[lo:hi] = True
    return m


@pytest.mark.parametrize("ranges, kind", [
    ([(100, 200)], "object"),
    ([(100, 190), (0, 10)], "object"),                      # IoU 0.9 / 1.0
    ([(0, 95), (100, 105)], "background"),                  # 95% floor / wall
    ([(100, 150), (200, 250)], "several objects"),          # half of each of two objects
    ([(100, 140)], "part of an object"),                    # 40% of one object, nothing else
    ([(100, 170), (0, 80)], "object + background"),         # most of one object and as much floor
])
def test_each_mask_gets_its_kind(ranges, kind):
    iou, got = classify_mask(_mask(*ranges), INSTANCE)
    assert got == kind and 0.0 <= iou <= 1.0
    assert (iou >= 0.5) == (kind == "object")


def test_buffer_is_analysed_over_iterations_and_merged(tmp_path):
    masks = [(0, _mask((100, 200))), (1, _mask((100, 140))), (2, _mask((200, 300))), (3, _mask((0, 90), (200, 205)))]
    with PseudoMaskBuffer(tmp_path / "pm", capacity=16, max_scene_points=512) as buffer:
        for iteration, m in masks:
            buffer.add("room", len(INSTANCE), np.flatnonzero(m), 9.0, iteration)
            buffer.flush()
    result = analyse_buffer(tmp_path / "pm", {"room": INSTANCE}, bins=2)
    stream = result["stream"]
    assert stream["masks"] == 4 and stream["precision"] == pytest.approx(0.5)
    assert stream["kinds"] == {"object": 0.5, "part of an object": 0.25, "object + background": 0.0,
                               "several objects": 0.0, "background": 0.25}
    assert sum(stream["iou_histogram"]) == 4
    first, second = result["by_iteration"]
    assert first["iterations"] == [0, 1] and first["masks"] == 2 and first["precision"] == pytest.approx(0.5)
    assert second["iterations"] == [2, 3] and second["masks"] == 2
    assert result["merged"]["masks"] == 3          # the part is 100% contained in object 1's mask: merged away
    js, md, png = write_buffer_analysis({"agent": result}, tmp_path / "buffers", "test")
    assert json.loads(js.read_text())["agent"]["stream"]["masks"] == 4 and png.stat().st_size > 0
    assert all(kind in md.read_text() for kind in KINDS)


def test_scenes_missing_from_ground_truth_are_left_out(tmp_path):
    with PseudoMaskBuffer(tmp_path / "pm") as buffer:
        buffer.add("other", len(INSTANCE), np.arange(100, 200), 9.0, 0)
        buffer.flush()
    result = analyse_buffer(tmp_path / "pm", {"room": INSTANCE})
    assert result["stream"]["masks"] == 0 and result["by_iteration"] == [] and result["merged"]["masks"] == 0
