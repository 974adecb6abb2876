import subprocess
import sys

import numpy as np
import pytest
import torch

from segmentation.augment import augment_points
from src.core.config import load_config
from src.data.datasets import iter_scenes
from src.core.errors import GrabsError
from src.masks.buffer import PseudoMaskBuffer
from segmentation.bundle import load_seg_bundle
from src.stages.seg import SegTrainer, gt_instance_masks, lr_factor, train_seg


@pytest.fixture(scope="module")
def cache(smoke_rooms_cache):
    return smoke_rooms_cache  # tests/conftest.py


def _cfg(tmp_path, cache, *extra):
    return load_config(["experiment=smoke", f"data.cache_dir={cache}", f"run.root={tmp_path}", "run.name=r", *extra])


def _buffer(tmp_path, cfg, skip_last=True):
    """A pseudo-mask buffer with the GT objects of every train room but the last (that one has none),
    flushed and left open (the RL run still going)."""
    buffer = PseudoMaskBuffer(tmp_path / "pm")
    scenes = list(iter_scenes(cfg.data, "train", 0))
    for scene in scenes[:-1] if skip_last else scenes:
        for mask in gt_instance_masks(scene):
            buffer.add(scene.scene_id, scene.num_points, np.flatnonzero(mask), 9.0, 0)
    buffer.flush()
    return buffer, scenes


def test_gt_instance_masks(cache, tmp_path):
    scene = next(iter_scenes(_cfg(tmp_path, cache).data, "train", 0))
    masks = gt_instance_masks(scene)
    ids = np.unique(scene.instance[scene.instance > 0])
    assert masks.shape == (len(ids), scene.num_points) and (masks.sum(0) <= 1).all()
    assert masks.any(0).sum() == (scene.instance > 0).sum()
    chairs = gt_instance_masks(scene, class_ids=[1])
    assert all((scene.semantic[m] == 1).all() for m in chairs)


def test_smoke_training_from_a_written_buffer(cache, tmp_path):
    cfg = _cfg(tmp_path, cache, f"seg.pseudo_masks={tmp_path / 'pm'}")
    store, scenes = _buffer(tmp_path, cfg)
    trainer = SegTrainer(cfg, tmp_path / "r")
    targets = trainer.targets()
    assert sorted(targets) == sorted(s.scene_id for s in scenes[:-1])  # the room without masks is skipped
    before = {k: v.clone() for k, v in trainer.model.state_dict().items()}
    summary = train_seg(cfg, tmp_path / "r")
    assert summary["epochs"] == 2 and summary["scenes"] == len(scenes) - 1
    model, payload = load_seg_bundle(tmp_path / "r")
    assert payload["targets"] == "pseudo"
    assert model.piece_gap is None                       # the bundle's post-processing, unless replaced
    assert load_seg_bundle(tmp_path / "r", inference={"piece_gap": 3.0, "nms_iou": 0.5})[0].piece_gap == 3.0
    with pytest.raises(GrabsError, match="unknown seg.inference key"):
        load_seg_bundle(tmp_path / "r", inference={"nms": 0.5})
    assert any(not torch.equal(before[k], v) for k, v in model.state_dict().items())
    assert (tmp_path / "r" / "seg.csv").exists() and (tmp_path / "r" / "seg_eval.json").exists()
    # masks added while "RL is still running" are seen at the next epoch
    last = scenes[-1]
    trainer = SegTrainer(cfg, tmp_path / "r2")
    assert last.scene_id not in trainer.targets()
    store.add(last.scene_id, last.num_points, np.flatnonzero(gt_instance_masks(last)[0]), 9.5, 1)
    store.flush()
    assert last.scene_id in trainer.targets()
    store.close()


def test_onecycle_ends_at_zero_when_only_some_rooms_have_masks(cache, tmp_path):
    assert lr_factor("onecycle", 0.025) == pytest.approx(0.5) and lr_factor("onecycle", 0.05) == pytest.approx(1.0)
    assert lr_factor("onecycle", 1.0) == pytest.approx(0.0) and lr_factor("constant", 1.0) == 1.0
    cfg = _cfg(tmp_path, cache, f"seg.pseudo_masks={tmp_path / 'pm'}", "seg.schedule=onecycle", "seg.batch_size=1")
    _buffer(tmp_path, cfg)[0].close()                     # the last room has no mask: fewer batches an epoch
    summary = SegTrainer(cfg, tmp_path / "r").train()
    assert summary["lr"] == pytest.approx(0.0, abs=1e-12)  # the schedule ran to its end


def test_resume_is_deterministic(cache, tmp_path):
    args = ["seg.targets=gt", "seg.epochs=2"]
    SegTrainer(_cfg(tmp_path, cache, *args, "run.name=straight"), tmp_path / "straight").train()
    SegTrainer(_cfg(tmp_path, cache, "seg.targets=gt", "seg.epochs=1", "run.name=split"), tmp_path / "split").train()
    resumed = SegTrainer(_cfg(tmp_path, cache, *args, "run.name=split"), tmp_path / "split")
    assert resumed.train()["resumed_from_epoch"] == 1
    a = torch.load(tmp_path / "straight" / "checkpoints" / "seg_last.pt", weights_only=True)["model"]
    b = torch.load(tmp_path / "split" / "checkpoints" / "seg_last.pt", weights_only=True)["model"]
    assert all(torch.allclose(a[k], b[k]) for k in a)


def test_inference_shapes_and_score_order(cache, tmp_path):
    cfg = _cfg(tmp_path, cache, "seg.targets=gt")
    trainer = SegTrainer(cfg, tmp_path / "r")
    scene = trainer.scenes[0]
    masks, scores = trainer.model.segment(torch.from_numpy(scene.points))
    assert masks.dtype == torch.bool and masks.shape[1] == scene.num_points and masks.shape[0] == scores.shape[0]
    assert masks.shape[0] <= 10 and torch.all(scores[:-1] >= scores[1:])  # synthetic rooms: 10 queries
    assert trainer.model.training  # segment() restores the mode


def test_bad_inputs(cache, tmp_path):
    with pytest.raises(GrabsError, match="seg.targets=pseudo needs seg.pseudo_masks"):
        SegTrainer(_cfg(tmp_path, cache), tmp_path / "r")
    with pytest.raises(GrabsError, match="not a pseudo-mask store"):
        SegTrainer(_cfg(tmp_path, cache, f"seg.pseudo_masks={tmp_path / 'nothing'}"), tmp_path / "r")
    PseudoMaskBuffer(tmp_path / "empty").close()
    with pytest.raises(GrabsError, match="no scene has a pseudo mask yet"):
        SegTrainer(_cfg(tmp_path, cache, f"seg.pseudo_masks={tmp_path / 'empty'}"), tmp_path / "r").train()
    (tmp_path / "bad.pt").write_bytes(b"garbage")
    with pytest.raises(GrabsError, match="bad.pt: corrupt checkpoint"):
        load_seg_bundle(tmp_path / "bad.pt")
    res = subprocess.run([sys.executable, "-m", "src.train", "seg", "experiment=smoke", f"data.cache_dir={cache}",
                          f"run.root={tmp_path}", "seg.head.n_querys=3"], capture_output=True, text=True)
    assert res.returncode == 2 and res.stderr.count("\n") == 1 and "n_querys" in res.stderr


def test_mismatched_checkpoint(cache, tmp_path):
    cfg = _cfg(tmp_path, cache, "seg.targets=gt", "seg.epochs=1")
    train_seg(cfg, tmp_path / "r")
    bundle = tmp_path / "r" / "checkpoints" / "seg.pt"
    payload = torch.load(bundle, weights_only=True)
    payload["seg_cfg"]["backbone"]["out_dim"] = 24
    torch.save(payload, tmp_path / "mismatch.pt")
    with pytest.raises(GrabsError, match=r"mismatch.pt: segmentation weight '.*' has shape"):
        load_seg_bundle(tmp_path / "mismatch.pt")


def test_init_from_starts_the_network_from_a_bundle(cache, tmp_path):
    cfg = _cfg(tmp_path, cache, "seg.targets=gt", "seg.epochs=1")
    train_seg(cfg, tmp_path / "r")
    trained = load_seg_bundle(tmp_path / "r")[0].state_dict()
    fresh = SegTrainer(_cfg(tmp_path, cache, "seg.targets=gt", "seg.seed=7"), tmp_path / "fresh").model.state_dict()
    tuned = SegTrainer(_cfg(tmp_path, cache, "seg.targets=gt", "seg.seed=7", f"seg.init_from={tmp_path / 'r'}"),
                       tmp_path / "tuned").model.state_dict()
    assert all(torch.equal(tuned[k], v) for k, v in trained.items())
    assert any(not torch.equal(fresh[k], v) for k, v in trained.items())
    with pytest.raises(GrabsError, match=r"seg.pt: segmentation \(seg.init_from\) weight '.*' has shape"):
        SegTrainer(_cfg(tmp_path, cache, "seg.targets=gt", "seg.backbone.out_dim=24", f"seg.init_from={tmp_path / 'r'}"),
                   tmp_path / "other")


def test_augmentation_is_rigid_up_to_scale_and_seeded():
    pts = np.random.default_rng(0).uniform(-2, 2, (500, 3)).astype(np.float32)
    cfg = load_config(["experiment=smoke"]).seg.augment
    a = augment_points(pts, np.random.default_rng(5), cfg)
    b = augment_points(pts, np.random.default_rng(5), cfg)
    assert np.array_equal(a, b) and a.shape == pts.shape
    d0 = np.linalg.norm(pts[:50, None] - pts[None, :50], axis=-1)
    d1 = np.linalg.norm(a[:50, None] - a[None, :50], axis=-1)
    ratio = d1[d0 > 0] / d0[d0 > 0]
    assert np.allclose(ratio, ratio[0], atol=1e-4) and 0.9 <= ratio[0] <= 1.1
    assert np.allclose(a[:, 2], pts[:, 2] * ratio[0], atol=1e-4)  # z is only scaled: floors stay floors


def test_min_hits_selects_the_training_masks(cache, tmp_path):
    """`rl.masks.min_hits=2`: the branch trains only on masks found twice (here one object, re-found)."""
    cfg = _cfg(tmp_path, cache, f"seg.pseudo_masks={tmp_path / 'pm'}", "rl.masks.min_hits=2")
    store, scenes = _buffer(tmp_path, cfg)
    trainer = SegTrainer(cfg, tmp_path / "r")
    assert trainer.targets() == {}
    first = gt_instance_masks(scenes[0])[0]
    store.add(scenes[0].scene_id, scenes[0].num_points, np.flatnonzero(first), 8.0, 1)   # found again
    store.flush()
    targets = trainer.targets()
    assert list(targets) == [scenes[0].scene_id] and np.array_equal(targets[scenes[0].scene_id], first[None])
    store.close()


def test_network_seed_changes_the_network_not_the_rooms(cache, tmp_path):
    """seg.seed: another network seed on the same rooms (one buffer, several trainings); null = the run's."""
    base = SegTrainer(_cfg(tmp_path, cache, "seg.targets=gt"), tmp_path / "a")
    same = SegTrainer(_cfg(tmp_path, cache, "seg.targets=gt", "seg.seed=0"), tmp_path / "b")
    other = SegTrainer(_cfg(tmp_path, cache, "seg.targets=gt", "seg.seed=1"), tmp_path / "c")
    weights = [torch.cat([p.detach().flatten() for p in t.model.parameters()]) for t in (base, same, other)]
    assert torch.equal(weights[0], weights[1]) and not torch.equal(weights[0], weights[2])
    assert [s.scene_id for s in other.scenes] == [s.scene_id for s in base.scenes]
    assert all(np.array_equal(a.points, b.points) for a, b in zip(other.scenes, base.scenes))

