"""Every bad value is one line naming it, with exit 2, before any work: config values out of their
kind's range (src/core/config_ranges.py), flags of `evaluate` and `segment`, outputs that cannot be
written, checkpoints of the right format with keys missing."""
import json
import os
from fnmatch import fnmatchcase
from pathlib import Path

import numpy as np
import pytest
import torch

from src.core.config import _flatten, group_choices, load_config
from src.core.config_ranges import ORDERED, RANGES, range_of
from src.evaluate import main as evaluate_main
from src.evaluation.metrics import InstanceEvaluator
from src.evaluation.scannet_export import write_scannet_predictions
from src.segment import main as segment_main
from src.train import main as train_main
from tests.conftest import one_line_error

ROOT = Path(__file__).resolve().parents[1]
SEG = str(ROOT / "weights" / "seg_synthetic.pt")
ROOM = str(ROOT / "examples" / "synthetic_room.npz")


@pytest.mark.parametrize("stage,token,words", [
    ("seg", "seg.batch_size=0", "an integer >= 1"), ("seg", "seg.batch_size=-2", "an integer >= 1"),
    ("seg", "seg.lr=-1", "a finite number > 0"), ("seg", "seg.checkpoint_every=0", "an integer >= 1"),
    ("seg", "seg.epochs=-3", "an integer >= 1"), ("seg", "seg.epochs=2.5", "an integer >= 1"),
    ("seg", "seg.lr=null", "a finite number > 0"), ("seg", "seg.inference.nms_iou=5", "a number in [0, 1], or null"),
    ("rl", "rl.n_agents=0", "an integer >= 1"), ("rl", "rl.n_agents=-2", "an integer >= 1"),
    ("rl", "rl.checkpoint_every=0", "an integer >= 1"), ("rl", "rl.iterations=-1", "an integer >= 1"),
    ("rl", "rl.ppo.gamma=1.5", "a number in [0, 1]"), ("rl", "rl.collector.workers=0", "an integer >= 1"),
    ("prior", "prior.iterations=0", "an integer >= 1"),
])
def test_a_config_value_out_of_range_is_one_line_before_any_work(tmp_path, capsys, stage, token, words):
    key, value = token.split("=")
    err = one_line_error(train_main, [stage, "experiment=smoke", f"run.root={tmp_path / 'runs'}", token], capsys)
    assert err.startswith(f"error: {key}=") and value.rstrip("0").rstrip(".") in err and err.endswith(f"expects {words}")
    assert not (tmp_path / "runs").exists()                  # no run folder: nothing started


@pytest.mark.parametrize("stage,token,shown,words", [
    ("seg", "seg.augment.xy_shift=-1", "seg.augment.xy_shift=-1", "a finite number >= 0"),
    ("seg", "seg.augment.scale=[1.2,0.8]", "seg.augment.scale=[1.2, 0.8]", "[low, high] with low <= high, each a finite number > 0"),
    ("seg", "seg.backbone.widths=[32,0]", "seg.backbone.widths=[32, 0]", "a list of integers >= 1"),
    ("prior", "prior.ema_decay=2", "prior.ema_decay=2", "a number in [0, 1)"),
    ("prior", "prior.decoder.width=0", "prior.decoder.width=0", "an integer >= 1"),
    ("prior", "prior.diffusion.beta_end=5", "prior.diffusion.beta_end=5", "a number in (0, 1)"),
    ("prior", "prior.lr_decay=-1", "prior.lr_decay=-1", "a finite number > 0"),
    ("prior", "prior.mesh.grid_resolution=0", "prior.mesh.grid_resolution=0", "an integer >= 2"),
    ("prior", "prior.diffusion.denoiser_width=0", "prior.diffusion.denoiser_width=0", "an integer >= 1"),
    ("data", "data.objects.per_class.train=0", "data.objects.per_class.train=0", "an integer >= 1"),
    ("data", "data.objects.n_surface=0", "data.objects.n_surface=0", "an integer >= 1"),
    ("rl", "rl.reward.positive=.nan", "rl.reward.positive=nan", "a finite number"),
    ("rl", "rl.container.structure.min_fraction=7", "rl.container.structure.min_fraction=7", "a number in [0, 1]"),
    ("rl", "policy.trunk_hidden=0", "policy.trunk_hidden=0", "an integer >= 1"),
    ("rl", "seed=-1", "seed=-1", "an integer >= 0"),
    ("prior", "prior.objectness.input_scale=-2", "prior.objectness.input_scale=-2", 'a finite number > 0, "extent", or null'),
    ("data", "logger=mlflow", "logger='mlflow'", "one of csv, wandb, tensorboard"),
    ("data", "run.wandb=disabled", "run.wandb='disabled'", "one of offline, online"),
])
def test_every_kind_of_key_out_of_range_is_one_line_before_any_work(tmp_path, capsys, stage, token, shown, words):
    err = one_line_error(train_main, [stage, "experiment=smoke", f"run.root={tmp_path / 'runs'}", token], capsys)
    assert err == f"error: {shown} is out of range: expects {words}"
    assert not (tmp_path / "runs").exists()


def _every_config():
    """The config of every group choice and every experiment."""
    configs = [load_config([f"{group}={choice}"]) for group in ("data", "policy", "prior", "rl", "seg")
               for choice in group_choices(group)]
    return configs + [load_config([f"experiment={name}"]) for name in group_choices("experiment")]


def _numeric(value) -> bool:
    number = lambda v: isinstance(v, (int, float)) and not isinstance(v, bool)   # noqa: E731
    return number(value) or (isinstance(value, list) and len(value) > 0 and all(map(number, value)))


# numeric keys no range rule covers, each with the reason
UNRULED: dict[str, str] = {}


OUT_OF_ORDER = {   # per ORDERED pair: a value that puts it out of order while in its own range
    "data.rooms.min_objects": "data.rooms.min_objects=9", "data.objects.partial.min_views": "data.objects.partial.min_views=13",
    "rl.container.min_radius": "rl.container.max_radius=0.1", "rl.container.init_radius": "rl.container.init_radius=1.6",
    "prior.diffusion.beta_start": "prior.diffusion.beta_start=0.5",
    "data.object_size_bounds.min_spread": "data=scans data.object_size_bounds.max_spread=0.1"}


@pytest.mark.parametrize("low,high", ORDERED)
def test_keys_that_come_in_order_are_one_line_when_they_do_not(tmp_path, capsys, low, high):
    token = {("rl.container.min_radius", "rl.container.init_radius"): "rl.container.init_radius=0.1"}.get(
        (low, high), OUT_OF_ORDER[low])
    err = one_line_error(train_main, ["seg", "experiment=smoke", f"run.root={tmp_path / 'runs'}", *token.split()], capsys)
    assert err.startswith(f"error: {low}=") and err.endswith(f"expects {low} <= {high}")
    assert not (tmp_path / "runs").exists()


def test_every_numeric_key_of_every_config_has_a_range():
    """Each number (or list of numbers) of every group choice and experiment is checked by a rule,
    and every shipped config lies in its ranges (load_config raises otherwise)."""
    numeric = {k for cfg in _every_config() for k, v in _flatten(cfg) if _numeric(v) and not k.startswith("choices.")}
    assert len(numeric) > 200 and {"seed", "seg.augment.scale", "prior.encoder.sa_radii"} <= numeric
    assert sorted(k for k in numeric if range_of(k) is None and k not in UNRULED) == []
    assert all(range_of(k) is None for k in UNRULED)                   # covered now: drop it from the list


def test_the_ranges_cover_real_keys_once():
    keys = {k for cfg in _every_config() for k, _ in _flatten(cfg)}
    for patterns in RANGES.values():
        assert all(any(fnmatchcase(k, p) for k in keys) for p in patterns), patterns
    for key in keys:
        assert sum(any(fnmatchcase(key, p) for p in patterns) for patterns in RANGES.values()) <= 1, key
    assert range_of("seg.lr") is not None and range_of("seg.targets") is None
    assert load_config(["seg.inference.nms_iou=null", "rl.ppo.gamma=1"]).rl.ppo.gamma == 1
    assert load_config(["prior.lr_milestones=[]", "prior.ema_decay=0"]).prior.lr_milestones == []
    assert load_config(["prior.objectness.input_scale=extent"]).prior.objectness.input_scale == "extent"


@pytest.mark.parametrize("argv,words", [
    (["seg", SEG, "--limit", "-1"], "--limit=-1 is out of range: expects an integer >= 1, or null"),
    (["seg", SEG, "--limit", "0"], "--limit=0 is out of range"),
    (["seg", SEG, "--min-points", "-5"], "--min-points=-5 is out of range: expects an integer >= 0"),
    (["seg", SEG, "--nms-iou", "5"], "--nms-iou=5.0 is out of range: expects a number in [0, 1], or null"),
    (["seg", SEG, "--mask-threshold", "1.5"], "--mask-threshold=1.5 is out of range: expects a number in (0, 1)"),
    (["seg", SEG, "--split", "bogus"], "--split bogus: unknown split; valid: train, val, test"),
    (["prior", str(ROOT / "weights" / "prior_synthetic.pt"), "--objects-per-class", "0"], "--objects-per-class=0"),
    (["baseline", "hdbscan", "--limit", "-1"], "--limit=-1 is out of range"),
])
def test_evaluate_flags_out_of_range(capsys, argv, words):
    assert words in one_line_error(evaluate_main, argv, capsys)


def test_segment_flag_out_of_range(tmp_path, capsys):
    err = one_line_error(segment_main, [ROOM, "--ckpt", SEG, "--out", str(tmp_path / "o"), "--nms-iou", "5"], capsys)
    assert "--nms-iou=5.0 is out of range" in err and not (tmp_path / "o").exists()


def test_outputs_that_cannot_be_written(tmp_path, capsys):
    a_file = tmp_path / "a_file"
    a_file.write_text("x")
    err = one_line_error(segment_main, [ROOM, "--ckpt", SEG, "--out", str(a_file)], capsys)
    assert f"--out {a_file}: exists and is not a folder" in err
    err = one_line_error(segment_main, [ROOM, "--ckpt", SEG, "--out", str(a_file / "sub")], capsys)
    assert f"{a_file} is a file, not a folder" in err
    err = one_line_error(evaluate_main, ["seg", SEG, "--out", str(a_file / "stem")], capsys)
    assert f"{a_file} is a file, not a folder" in err
    if os.geteuid() != 0:       # root may write to a folder without write permission
        locked = tmp_path / "locked"
        locked.mkdir()
        locked.chmod(0o500)
        err = one_line_error(segment_main, [ROOM, "--ckpt", SEG, "--out", str(locked / "out")], capsys)
        assert f"--out {locked / 'out'}: {locked} is not writable" in err


@pytest.mark.skipif(not Path("/proc/self").is_dir(), reason="no /proc")
def test_outputs_under_proc_are_not_writable_even_for_root(tmp_path, capsys):
    """The check writes: os.access says /proc is writable to root, a file made there fails."""
    err = one_line_error(segment_main, [ROOM, "--ckpt", SEG, "--out", "/proc/self/grabs-out"], capsys)
    assert err.startswith("error: --out /proc/self/grabs-out: /proc/self is not writable (")
    gt = tmp_path / "gt"
    gt.mkdir()
    err = one_line_error(evaluate_main, ["seg", "--pred", "/proc/self", "--gt", str(gt)], capsys)   # default --out
    assert err.startswith("error: --out /proc/self/seg_eval.md: /proc/self is not writable (")
    err = one_line_error(train_main, ["seg", "experiment=smoke", "run.root=/proc/self/runs"], capsys)
    assert err.startswith("error: run.root /proc/self/runs: /proc/self is not writable (")


def test_a_checkpoint_of_the_right_format_with_keys_missing(tmp_path, capsys):
    torch.save({"format": "grabs-seg", "model": {}}, tmp_path / "seg.pt")
    torch.save({"format": "grabs-prior", "kind": "vae"}, tmp_path / "prior.pt")
    err = one_line_error(evaluate_main, ["seg", str(tmp_path / "seg.pt")], capsys)
    assert err.endswith("seg.pt: incomplete grabs-seg checkpoint: no targets, seg_cfg, data_cfg, seed")
    err = one_line_error(segment_main, [ROOM, "--ckpt", str(tmp_path / "seg.pt"), "--out", str(tmp_path / "o")], capsys)
    assert "incomplete grabs-seg checkpoint" in err
    err = one_line_error(evaluate_main, ["prior", str(tmp_path / "prior.pt")], capsys)
    assert err.endswith("prior.pt: incomplete grabs-prior checkpoint: no prior_cfg, data_cfg, seed, orientation, shape_prior")


def test_a_labelled_scene_without_predictions_counts_as_no_detections(tmp_path):
    """A --pred folder holding one of two labelled rooms: the other's objects are all missed, and
    the table says so."""
    from src.data.scene import load_scene

    gt = tmp_path / "gt"
    gt.mkdir()
    room = load_scene(ROOM)
    np.savez(gt / "a.npz", points=room.points, instance=room.instance, semantic=room.semantic)
    np.savez(gt / "b.npz", points=room.points, instance=room.instance, semantic=room.semantic)
    ids = np.unique(room.instance[room.instance > 0])
    masks = np.stack([room.instance == i for i in ids])
    scores = np.linspace(0.9, 0.5, len(ids))
    write_scannet_predictions(tmp_path / "pred", "a", masks, scores, 1)
    stem = tmp_path / "eval"
    assert evaluate_main(["seg", "--pred", str(tmp_path / "pred"), "--gt", str(gt), "--out", str(stem)]) == 0
    expected = InstanceEvaluator(min_points=100, void_semantic_ids=(0,))
    expected.add(masks, scores, room.instance, room.semantic)
    expected.add(np.zeros((0, room.num_points), bool), np.zeros(0), room.instance, room.semantic)
    expected = expected.compute()
    got = json.loads(stem.with_suffix(".json").read_text())
    assert got["scenes"] == 2 and got["gt_without_predictions"] == 1 and got["AP50"] == pytest.approx(expected["AP50"])
    assert got["num_gt"] == 2 * len(ids) and got["AP50"] < 0.75        # half the objects are missed
    assert "2 scenes (1 without predictions, counted as no detections)" in stem.with_suffix(".md").read_text()


def _broken_seg(payload):
    payload["seg_cfg"] = {}
    return "seg_cfg has no backbone, head, inference"


def _seg_head_out_of_range(payload):
    payload["seg_cfg"]["head"]["hidden_dim"] = "wide"
    return "seg_cfg: seg.head.hidden_dim='wide' is out of range: expects an integer >= 1"


def _seg_head_not_a_mapping(payload):
    payload["seg_cfg"]["head"] = 5
    return "broken bundle: its contents do not build (AttributeError: 'int' object has no attribute"


def _seg_data_not_a_mapping(payload):
    payload["data_cfg"] = "synthetic"
    return "broken bundle: data_cfg is a str, not a mapping"


def _seg_class_ids_out_of_range(payload):
    payload["data_cfg"]["segmentation"] = {"eval_class_ids": [-3]}
    return "data_cfg: data.segmentation.eval_class_ids=[-3] is out of range: expects a list of integers >= 0, or null"


def _seg_weights_not_a_mapping(payload):
    payload["model"] = {k: "weights" for k in payload["model"]}
    return "broken bundle: its contents do not build (AttributeError"


@pytest.mark.parametrize("breaks", [_broken_seg, _seg_head_out_of_range, _seg_head_not_a_mapping, _seg_data_not_a_mapping,
                                    _seg_class_ids_out_of_range, _seg_weights_not_a_mapping])
def test_a_seg_bundle_with_broken_contents_is_one_line(tmp_path, capsys, breaks):
    payload = torch.load(SEG, weights_only=True)
    words = breaks(payload)
    torch.save(payload, tmp_path / "seg.pt")
    err = one_line_error(evaluate_main, ["seg", str(tmp_path / "seg.pt"), "--no-progress"], capsys)
    assert err.startswith(f"error: {tmp_path / 'seg.pt'}: ") and words in err
    err = one_line_error(segment_main, [ROOM, "--ckpt", str(tmp_path / "seg.pt"), "--out", str(tmp_path / "o")], capsys)
    assert words in err and not (tmp_path / "o").exists()


@pytest.mark.parametrize("key,value,words", [
    ("prior_cfg", {}, "prior_cfg has no encoder, decoder, objectness"),
    ("data_cfg", [], "data_cfg is a list, not a mapping"),
    ("kind", "gan", "unknown prior kind 'gan'"),
    ("seed", "abc", "its contents do not build (ValueError"),
    ("orientation", 3, "its contents do not build (TypeError"),
])
def test_a_prior_bundle_with_broken_contents_is_one_line(tmp_path, capsys, key, value, words):
    payload = torch.load(ROOT / "tests" / "fixtures" / "quick_prior.pt", weights_only=True)
    payload[key] = value
    torch.save(payload, tmp_path / "prior.pt")
    err = one_line_error(evaluate_main, ["prior", str(tmp_path / "prior.pt"), "--no-progress"], capsys)
    assert err.startswith(f"error: {tmp_path / 'prior.pt'}: broken bundle: ") and words in err
