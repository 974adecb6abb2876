"""The latent check (our option): reference fit, the service's use of it, and bundles."""
import numpy as np
import pytest
import torch

from priors.latent_reference import LatentReference
from src.core.errors import GrabsError
from tests.priors.test_service import _batch, _plane, _service, _sphere


def test_fit_threshold_is_the_leave_one_out_quantile():
    codes = np.arange(10, dtype=np.float32)[:, None]          # 1-D codes 0..9, spacing 1
    ref = LatentReference.fit(codes, k=1, quantile=1.0)
    assert ref.threshold == pytest.approx(1.0)                 # every code's nearest other code is 1 away
    typical, dist = ref.typical(torch.tensor([[4.5], [11.5]]))
    assert typical.tolist() == [True, False] and dist.tolist() == pytest.approx([0.5, 2.5])
    again = LatentReference.from_state_dict(ref.state_dict())
    assert again.threshold == ref.threshold and torch.equal(again.latents, ref.latents)
    with pytest.raises(GrabsError, match="codes of size 1"):
        ref.distance(torch.zeros(1, 3))
    with pytest.raises(GrabsError, match="more than k=5"):
        LatentReference.fit(codes[:3], k=5)
    with pytest.raises(GrabsError, match="malformed"):
        LatentReference.from_state_dict({"latents": codes})


def test_service_rejects_atypical_latents_without_reconstructing():
    rng = np.random.default_rng(0)
    # reference: the analytic prior's codes (radii) of spheres of radius 0.33..0.37
    fit_svc = _service()
    spheres = _batch([_sphere(rng, 400, r=r) for r in np.linspace(0.33, 0.37, 12)])
    codes = fit_svc.candidate_latents(*spheres)
    assert codes.shape == (12, 1)
    ref = LatentReference.fit(codes.numpy(), k=3, quantile=1.0)
    pts, valid = _batch([_sphere(rng, 400), _plane(rng, 400), _sphere(rng, 300, r=0.25)])
    plain = _service().score(pts, valid)
    assert plain.positive.tolist() == [True, False, True] and np.isnan(plain.typicality).all()
    svc = _service(latent_reference=ref)
    checked = svc.score(pts, valid)
    assert checked.positive.tolist() == [True, False, False]   # the smaller sphere's code is atypical
    assert checked.typicality[0] <= ref.threshold < checked.typicality[2]
    assert svc.reconstructions == 1                             # only the typical candidate was reconstructed
    assert checked.chamfer[0] == plain.chamfer[0] and np.isinf(checked.chamfer[2])
    for i in range(3):                                          # batching never changes a result
        one = svc.score(pts[i:i + 1], valid[i:i + 1])
        for a, b in zip(one.row(0), checked.row(i)):
            np.testing.assert_array_equal(a, b)


def test_bundle_carries_the_reference_to_evaluation_and_reward(tmp_path):
    from priors.bundle import load_prior_bundle
    from priors.evaluation import evaluate_prior
    from src.core.checkpoint import load_checkpoint, save_checkpoint
    from src.core.config import load_config
    from src.stages.prior import train_prior

    cfg = load_config(["experiment=smoke", f"data.cache_dir={tmp_path / 'cache'}", f"run.root={tmp_path}", "run.name=r",
                       "prior.objectness.latent_check.enabled=true", "prior.objectness.latent_check.objects_per_class=4",
                       "prior.objectness.latent_check.k=2"])
    train_prior(cfg, tmp_path / "r")
    bundle = load_prior_bundle(tmp_path / "r")
    ref = bundle["latent_reference"]
    assert ref is not None and ref.k == 2 and ref.latents.shape[1] == int(cfg.prior.latent_dim) and len(ref.latents) > 2
    summary = evaluate_prior(bundle, tmp_path / "eval", objects_per_class=2, non_objects_per_kind=2, progress=False)
    assert summary["latent_check"] and summary["latent_threshold"] == ref.threshold
    for entry in [*summary["per_class"].values(), *summary["non_objects"].values()]:
        assert len(entry["typicalities"]) == 2 and entry["accept_rate"] <= entry["accept_rate_chamfer_only"]
    assert "typical latent" in (tmp_path / "eval" / "prior_eval.md").read_text()
    from src.rl.reward import build_reward_service
    reward = build_reward_service(load_config(["experiment=smoke", "rl.reward.cap_margin=0.03", "rl.reward.min_height=0.05",
                                              "rl.reward.split.share=0.2", "rl.reward.split.gap=4",
                                              "rl.reward.side.margin=0.04"]), tmp_path / "r")
    s = reward.settings
    assert reward.latent_reference is not None and s.cut_height == pytest.approx(1.05 - 0.03)
    assert s.min_height == pytest.approx(0.05) and (s.split_share, s.split_gap) == (0.2, 4.0)
    assert (s.side_margin, s.side_share) == (0.04, 0.05)
    plain = build_reward_service(load_config(["experiment=smoke"]), tmp_path / "r")
    s = plain.settings
    assert s.cut_height is None and s.min_height is None and s.split_share is None and s.side_margin is None
    with pytest.raises(GrabsError, match=r"rl.reward.split needs share in \(0, 0.5\]"):
        build_reward_service(load_config(["experiment=smoke", "rl.reward.split.share=0.8"]), tmp_path / "r")
    with pytest.raises(GrabsError, match=r"rl.reward.side.margin=-0.1 is out of range: expects a finite number > 0, or null"):
        build_reward_service(load_config(["experiment=smoke", "rl.reward.side.margin=-0.1"]), tmp_path / "r")
    with pytest.raises(GrabsError, match="cap_margin needs a container height cap"):
        build_reward_service(load_config(["experiment=smoke", "rl.reward.cap_margin=0.03",
                                          "data.container_max_height=null"]), tmp_path / "r")
    path = tmp_path / "r" / "checkpoints" / "prior.pt"
    payload = load_checkpoint(path, "grabs-prior")
    payload["latent_reference"] = None
    save_checkpoint(path, payload)
    with pytest.raises(GrabsError, match="no latent reference"):
        load_prior_bundle(path)
