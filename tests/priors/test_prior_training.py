import json
import subprocess
import sys

import numpy as np
import pytest
import torch

from priors.bundle import load_prior_bundle
from src.core.config import load_config
from src.core.errors import GrabsError
from src.stages.prior import PriorTrainer, train_prior


@pytest.fixture(scope="module")
def cache(tmp_path_factory):
    return str(tmp_path_factory.mktemp("cache"))


@pytest.mark.parametrize("kind", ["vae", "ae", "diffusion"])
def test_smoke_training_of_every_prior_kind(kind, tmp_path, cache):
    cfg = load_config([f"prior={kind}", "experiment=smoke", f"data.cache_dir={cache}", f"run.root={tmp_path}", "run.name=r"])
    trainer = PriorTrainer(cfg, tmp_path / "r")
    before = {k: v.clone() for k, v in trainer.shape_prior.state_dict().items()}
    summary = train_prior(cfg, tmp_path / "r")
    assert summary["orientation_iterations"] == 2 and summary["generative_iterations"] == 2
    assert ("diffusion_iterations" in summary) == (kind == "diffusion")
    bundle = load_prior_bundle(tmp_path / "r")
    assert bundle["kind"] == kind and (bundle["diffusion"] is not None) == (kind == "diffusion")
    after = bundle["shape_prior"].state_dict()
    assert any(not torch.equal(before[k], after[k]) for k in before)  # training changed the weights
    assert (tmp_path / "r" / "orientation.csv").exists() and (tmp_path / "r" / "generative.csv").exists()


def test_symmetric_loss_option_feeds_each_objects_turns(tmp_path, cache):
    """prior.orientation.symmetric_loss: f_R's batches carry each object's quarter turns (turn 0 always,
    the same turns as the evaluation finds), f_R trains on them and logs its error up to them."""
    from priors.symmetry import turn_flags, yaw_symmetries

    args = ["experiment=smoke", f"data.cache_dir={cache}", f"run.root={tmp_path}", "run.name=r", "prior.stages=[orientation]",
            "prior.orientation.symmetric_loss=true"]
    cfg = load_config(args)
    trainer = PriorTrainer(cfg, tmp_path / "r")
    batch = trainer.sampler.batch(6, np.random.default_rng(0), torch.Generator().manual_seed(0), with_sdf=False)
    assert batch["yaw_turns"].shape == (6, 4) and batch["yaw_turns"][:, 0].all()
    key = trainer.sampler.keys[0]
    surface = trainer.sampler.samples(key).surface
    assert (trainer.sampler.yaw_turns(key) == turn_flags(yaw_symmetries(surface[:: max(1, len(surface) // 5000)]))).all()
    assert "yaw_turns" not in PriorTrainer(load_config(args[:-1]), tmp_path / "p").sampler.batch(
        2, np.random.default_rng(0), torch.Generator().manual_seed(0), with_sdf=False)      # the paper's batches
    train_prior(cfg, tmp_path / "r")
    row = (tmp_path / "r" / "orientation.csv").read_text().splitlines()
    assert "median_yaw_error_symmetric_deg" in row[0]
    header, last = row[0].split(","), row[-1].split(",")
    sym, plain = (float(last[header.index(k)]) for k in ("median_yaw_error_symmetric_deg", "median_yaw_error_deg"))
    assert 0.0 <= sym <= plain + 1e-6


def test_lr_milestones_decay_f_gs_rate_and_a_resume_keeps_the_schedule(tmp_path, cache):
    """prior.lr_milestones: f_G's lr is multiplied by lr_decay from each milestone on, also in a run
    stopped before the milestone and started again."""
    args = ["experiment=smoke", f"data.cache_dir={cache}", f"run.root={tmp_path}", "prior.lr_milestones=[2]",
            "prior.lr_decay=0.5", "prior.log_every=1", "prior.iterations=3", "prior.checkpoint_every=1"]
    train_prior(load_config(args + ["run.name=r", "prior.iterations=1"]), tmp_path / "r")
    cfg = load_config(args + ["run.name=r"])
    train_prior(cfg, tmp_path / "r")
    import csv

    with open(tmp_path / "r" / "generative.csv") as fh:
        lrs = [float(r["lr"]) for r in csv.DictReader(fh)]
    base = float(cfg.prior.lr)
    assert lrs == pytest.approx([base, base, base * 0.5])
    assert "lr" not in (tmp_path / "r" / "orientation.csv").read_text().splitlines()[0].split(",")   # f_G's option only


def test_select_best_ends_the_stage_with_its_best_validated_weights(tmp_path, cache, monkeypatch):
    """prior.validation.select=best: the bundle's f_G is the one of the best validation AUC (step 2
    of 3 here), also when that best was found in an earlier start of the run."""
    aucs = {1: 0.6, 2: 0.9, 3: 0.7, 4: 0.8}
    seen = {}

    def validate(self, stage, iteration, train_seconds):
        if stage == "generative":
            seen[iteration] = {k: v.clone() for k, v in self.shape_prior.state_dict().items()}
        return {"verdict_auc": aucs.get(iteration, 0.0), "median_of_class_median_yaw_symmetric_deg": 1.0}

    monkeypatch.setattr(PriorTrainer, "validate", validate)
    args = ["experiment=smoke", f"data.cache_dir={cache}", f"run.root={tmp_path}", "run.name=r",
            "prior.validation.every=1", "prior.validation.select=best", "prior.checkpoint_every=1"]
    train_prior(load_config(args + ["prior.iterations=3"]), tmp_path / "r")
    summary = train_prior(load_config(args + ["prior.iterations=4"]), tmp_path / "r")   # resumed: 0.8 < 0.9
    assert summary["generative_selected_iteration"] == 2
    bundled = load_prior_bundle(tmp_path / "r")["shape_prior"].state_dict()
    for key, value in seen[2].items():
        if "latent_norm" not in key and "mu_norm" not in key:     # re-measured on the chosen f_G
            torch.testing.assert_close(bundled[key], value)
    assert not all(torch.equal(bundled[k], seen[4][k]) for k in seen[4])
    with pytest.raises(GrabsError, match="select must be last or best"):
        train_prior(load_config(args + ["prior.validation.select=top", "run.name=q"]), tmp_path / "q")


def test_resume_continues_from_the_checkpoint(tmp_path, cache):
    base = ["experiment=smoke", f"data.cache_dir={cache}", f"run.root={tmp_path}", "run.name=r", "prior.stages=[orientation]"]
    train_prior(load_config(base), tmp_path / "r")
    summary = train_prior(load_config(base + ["prior.orientation.iterations=4"]), tmp_path / "r")
    assert summary["orientation_resumed_from"] == 2 and summary["orientation_iterations"] == 4
    rows = (tmp_path / "r" / "orientation.csv").read_text().splitlines()
    assert [r.split(",")[0] for r in rows] == ["step", "1", "2", "3", "4"]


def test_resume_is_deterministic(tmp_path, cache):
    args = ["experiment=smoke", f"data.cache_dir={cache}", f"run.root={tmp_path}", "prior.stages=[orientation]",
            "prior.orientation.iterations=4"]
    train_prior(load_config(args + ["run.name=straight"]), tmp_path / "straight")
    train_prior(load_config(args + ["run.name=split", "prior.orientation.iterations=2"]), tmp_path / "split")
    train_prior(load_config(args + ["run.name=split"]), tmp_path / "split")
    a = torch.load(tmp_path / "straight" / "checkpoints" / "orientation.pt", weights_only=True)["model"]
    b = torch.load(tmp_path / "split" / "checkpoints" / "orientation.pt", weights_only=True)["model"]
    assert all(torch.allclose(a[k], b[k]) for k in a)


def test_corrupt_and_mismatched_checkpoints(tmp_path, cache):
    cfg = load_config(["experiment=smoke", f"data.cache_dir={cache}", f"run.root={tmp_path}", "run.name=r"])
    train_prior(cfg, tmp_path / "r")
    bundle = tmp_path / "r" / "checkpoints" / "prior.pt"
    payload = torch.load(bundle, weights_only=True)
    payload["prior_cfg"]["decoder"]["width"] = 48  # the weights were built with width 32
    torch.save(payload, tmp_path / "mismatch.pt")
    with pytest.raises(GrabsError, match=r"mismatch.pt: shape prior weight '.*' has shape"):
        load_prior_bundle(tmp_path / "mismatch.pt")
    (tmp_path / "corrupt.pt").write_bytes(bundle.read_bytes()[:200])
    with pytest.raises(GrabsError, match="corrupt.pt: corrupt checkpoint"):
        load_prior_bundle(tmp_path / "corrupt.pt")
    with pytest.raises(GrabsError, match="checkpoint format is 'grabs-prior-stage'"):
        load_prior_bundle(tmp_path / "r" / "checkpoints" / "orientation.pt")
    res = subprocess.run([sys.executable, "-m", "src.evaluate", "prior", str(tmp_path / "corrupt.pt")],
                         capture_output=True, text=True)
    assert res.returncode == 2 and res.stderr.startswith("error: ") and "corrupt checkpoint" in res.stderr


def test_evaluate_cli_writes_table(tmp_path, cache):
    cfg = load_config(["experiment=smoke", f"data.cache_dir={cache}", f"run.root={tmp_path}", "run.name=r"])
    train_prior(cfg, tmp_path / "r")
    res = subprocess.run([sys.executable, "-m", "src.evaluate", "prior", str(tmp_path / "r"), "--no-progress",
                          "--cache-dir", cache], capture_output=True, text=True)
    assert res.returncode == 0, res.stderr
    assert "| chair |" in res.stdout and (tmp_path / "r" / "eval" / "prior_eval.json").exists()
    summary = json.loads((tmp_path / "r" / "eval" / "prior_eval.json").read_text())
    for entry in [*summary["per_class"].values(), *summary["non_objects"].values()]:
        # one verdict Chamfer per judged set, consistent with the accept rate at δ_c
        cds = np.array(entry["verdict_chamfers"], dtype=float)
        assert len(cds) == entry["n"]
        assert np.mean(cds < summary["chamfer_threshold"]) == pytest.approx(entry["accept_rate"])
    assert "verdict CD" in res.stdout and 0.0 <= summary["verdict_auc"] <= 1.0
    swept = {r["chamfer_threshold"]: r for r in summary["threshold_sweep"]}
    assert swept[0.10]["objects_accept_rate"] == pytest.approx(summary["objects_accept_rate_chamfer_only"])
    assert summary["split"] == "test" and "test split" in res.stdout
    val = subprocess.run([sys.executable, "-m", "src.evaluate", "prior", str(tmp_path / "r"), "--no-progress",
                          "--cache-dir", cache, "--split", "val", "--objects-per-class", "1", "--non-objects-per-kind", "1"],
                         capture_output=True, text=True)
    assert val.returncode == 0, val.stderr
    on_val = json.loads((tmp_path / "r" / "eval" / "val" / "prior_eval.json").read_text())
    assert on_val["split"] == "val" and "val split" in val.stdout   # thresholds are chosen here, never on test


def test_yaw_symmetries_of_a_box_a_square_and_a_chair():
    import math

    from priors.symmetry import symmetric_yaw_error, yaw_symmetries

    rng = np.random.default_rng(0)

    def box_surface(half, n=5000):  # points pushed onto the faces of an axis-aligned box
        p = rng.uniform(-1, 1, (n, 3))
        face = np.abs(p).argmax(1)
        p[np.arange(n), face] = np.sign(p[np.arange(n), face])
        return p * half

    box = box_surface([0.5, 0.2, 0.4])                 # 180° twin only
    square = box_surface([0.3, 0.3, 0.5])              # every quarter turn
    assert yaw_symmetries(box) == pytest.approx([0.0, math.pi])
    assert yaw_symmetries(square) == pytest.approx([0.0, math.pi / 2, math.pi, 3 * math.pi / 2])
    chair = np.concatenate([box, box_surface([0.5, 0.05, 0.4], 3000) + [0, 0.25, 0.8]])  # a back: none
    assert yaw_symmetries(chair) == [0.0]
    assert symmetric_yaw_error(math.radians(175), [0.0, math.pi]) == pytest.approx(math.radians(5))
    assert symmetric_yaw_error(math.radians(-100), [0.0]) == pytest.approx(math.radians(100))


def test_verdict_auc_ranks_objects_below_non_objects():
    from priors.evaluation import verdict_auc

    assert verdict_auc([0.02, 0.05], [0.2, float("inf")]) == 1.0       # separable at some δ_c
    assert verdict_auc([0.2, float("inf")], [0.02, 0.05]) == 0.0
    assert verdict_auc([0.05, 0.1], [0.05, 0.1]) == 0.5                 # no better than chance
    assert np.isnan(verdict_auc([], [0.1]))


def test_threshold_sweep_counts_the_chamfer_test_at_each_threshold():
    from priors.evaluation import threshold_sweep

    per_class = {"chair": {"verdict_chamfers": [0.02, 0.05, 0.2, float("inf")]}, "sofa": {"verdict_chamfers": [0.03, 0.03]}}
    non = {"floor_or_wall": {"verdict_chamfers": [0.09, 0.2]}, "half_object": {"verdict_chamfers": [0.035, 0.045]}}
    rows = {r["chamfer_threshold"]: r for r in threshold_sweep(per_class, non, (0.04, 0.1))}
    assert rows[0.04]["objects_accept_rate"] == pytest.approx((1 / 4 + 1) / 2)
    assert rows[0.04]["non_objects_accept_rate"] == pytest.approx(0.25)
    assert rows[0.04]["worst_kind"] == "half_object" and rows[0.04]["worst_kind_accept_rate"] == 0.5
    assert rows[0.1]["objects_accept_rate"] == pytest.approx((2 / 4 + 1) / 2) and rows[0.1]["worst_kind_accept_rate"] == 1.0


def test_a_finished_run_started_again_keeps_its_bundle(tmp_path, cache):
    base = ["experiment=smoke", f"data.cache_dir={cache}", f"run.root={tmp_path}", "run.name=r"]
    train_prior(load_config(base), tmp_path / "r")
    bundle = tmp_path / "r" / "checkpoints" / "prior.pt"
    first = bundle.stat().st_mtime_ns
    train_prior(load_config(base), tmp_path / "r")
    assert bundle.stat().st_mtime_ns == first                    # nothing changed: the bundle is kept
    train_prior(load_config(base + ["prior.objectness.latent_check.enabled=true",
                                    "prior.objectness.latent_check.objects_per_class=4"]), tmp_path / "r")
    assert bundle.stat().st_mtime_ns != first                    # another config: a new bundle
    assert load_prior_bundle(bundle)["latent_reference"] is not None


def test_validation_curve_is_logged_and_survives_a_resume(tmp_path, cache):
    """prior.validation.every logs the verdict on the fixed validation set against training time;
    a run stopped and started again logs the same verdicts as one that ran straight through."""
    args = ["experiment=smoke", f"data.cache_dir={cache}", f"run.root={tmp_path}", "prior.iterations=4",
            "prior.validation.every=2", "prior.validation.objects_per_class=1", "prior.validation.non_objects_per_kind=1",
            "prior.latent_norm=batch", "prior.latent_norm_batches=2"]
    train_prior(load_config(args + ["run.name=straight"]), tmp_path / "straight")
    train_prior(load_config(args + ["run.name=split", "prior.iterations=2"]), tmp_path / "split")
    train_prior(load_config(args + ["run.name=split"]), tmp_path / "split")
    import csv

    def rows(run, stage):
        with open(tmp_path / run / "validation.csv") as fh:
            return [r for r in csv.DictReader(fh) if r["stage"] == stage]

    # f_R's stage logs its yaw errors (plain, up to symmetry, worst class), on the same clock rules
    fr_straight, fr_split = rows("straight", "orientation"), rows("split", "orientation")
    assert [r["step"] for r in fr_straight] == ["0", "2"] == [r["step"] for r in fr_split]  # smoke: 2 f_R iterations
    for key in ("median_of_class_median_yaw_deg", "median_of_class_median_yaw_symmetric_deg", "max_class_median_yaw_symmetric_deg"):
        assert [r[key] for r in fr_straight] == [r[key] for r in fr_split]
        assert all(0.0 <= float(r[key]) <= 180.0 for r in fr_straight)
    assert all(float(r["median_of_class_median_yaw_symmetric_deg"]) <= float(r["median_of_class_median_yaw_deg"]) + 1e-9
               for r in fr_straight)
    assert fr_straight[0]["verdict_auc"] == ""                      # no verdict before f_G is trained
    straight, split = rows("straight", "generative"), rows("split", "generative")
    assert [r["step"] for r in straight] == ["0", "2", "4"] and [r["step"] for r in split] == ["0", "2", "4"]
    for key in ("verdict_auc", "objects_accept_rate", "non_objects_accept_rate", "median_of_class_median_yaw_deg",
                "median_of_class_median_yaw_symmetric_deg", "accept_half_object", "sdf_near_l1", "sdf_near_sign_error",
                "sdf_uniform_sign_error"):
        assert [r[key] for r in straight] == [r[key] for r in split]
    # the SDF diagnostics: the zero field's L1 is a property of the set, the errors are shares
    assert len({r["sdf_near_l1_of_zero"] for r in straight}) == 1 and float(straight[0]["sdf_near_l1_of_zero"]) > 0
    assert all(0.0 <= float(r[k]) <= 1.0 for r in straight for k in ("sdf_near_sign_error", "sdf_uniform_sign_error"))
    assert float(split[0]["train_seconds"]) == 0 < float(split[1]["train_seconds"]) <= float(split[2]["train_seconds"])  # the clock continues over starts
    from priors.curves import plot_curves

    png = plot_curves([tmp_path / "straight", tmp_path / "split"], tmp_path / "curves.png", offsets_hours=[0.0, 1.0])
    assert png.stat().st_size > 0
    saved = json.loads((tmp_path / "curves.json").read_text())["runs"]
    assert [r["verdict_auc"] for r in saved["split"]["rows"] if "verdict_auc" in r] == [float(r["verdict_auc"]) for r in split]
    with pytest.raises(GrabsError, match="validation.csv does not exist"):
        plot_curves([tmp_path / "none"], tmp_path / "x.png")
