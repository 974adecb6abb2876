"""The reward with a trained prior: objects positive, floor/wall crops negative.

`tests/fixtures/quick_prior.pt` is the Stage-1 prior of the README's larger quick configuration
(`runs/quick-vae-20k`: f_R 10000, f_G 12000 iterations, latent check on), trained on the quick
synthetic objects' train split. The objects scored here are unseen test objects; the floor and
wall crops come from test rooms.
"""
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from priors.bundle import load_prior_bundle
from priors.symmetry import yaw_matrix
from priors.non_objects import floor_or_wall
from priors.service import PriorService
from priors.verdict_settings import VerdictSettings
from src.core.config import load_config
from src.data.object_store import ObjectKey, ObjectStore

FIXTURE = Path(__file__).resolve().parent.parent / "fixtures" / "quick_prior.pt"
K = 1024


@pytest.fixture(scope="module")
def trained(tmp_path_factory):
    bundle = load_prior_bundle(FIXTURE)
    data_cfg = load_config(["experiment=quick"]).data
    store = ObjectStore(data_cfg, bundle["seed"], cache_dir=tmp_path_factory.mktemp("objects"))
    return bundle, data_cfg, store


def _service(bundle, **checks):
    """The bundle's own verdict, with the reward checks `checks` on."""
    return PriorService.from_bundle(bundle, replace(VerdictSettings.from_bundle(bundle), **checks))


def _objects(store, rng):
    """Three test sofas and three test telephones standing on the floor at (2, 1), turned at random
    about the vertical: (6, K, 3) in the scene frame the env passes (z = height above the floor)."""
    out = []
    for category in ("sofa", "telephone"):
        for i in range(3):
            surface = store.samples(ObjectKey(category, "test", i)).surface
            p = surface[rng.choice(len(surface), K, replace=False)] @ yaw_matrix(rng.uniform(-np.pi, np.pi)).T
            out.append(p - [0.0, 0.0, p[:, 2].min()] + [2.0, 1.0, 0.0])
    return np.stack(out).astype(np.float32)


@pytest.mark.slow
def test_trained_prior_accepts_objects_and_rejects_floor_and_walls(trained):
    bundle, data_cfg, store = trained
    rng = np.random.default_rng(0)
    objects = _objects(store, rng)
    walls = np.stack([floor_or_wall(store, data_cfg, rng, K, i) for i in range(8)]).astype(np.float32)
    valid = np.ones((6, K), bool)

    paper = _service(bundle)  # the paper's verdict (+ the bundle's latent check)
    got = paper.score(objects, valid)
    assert got.positive.all(), got.chamfer
    assert (got.mask.sum(1) >= 50).all()
    assert np.allclose(got.score, 10.0 - got.chamfer)
    fw = paper.score(walls, np.ones((8, K), bool))
    # without the env's checks this prior passes some of them (its Stage-1 evaluation: 10 of 20
    # floor/wall crops), here at most half
    assert fw.positive.mean() <= 0.5, fw.chamfer
    assert (fw.score[~fw.positive] == 0.0).all()

    # with the cap check the env turns on (cap 1.05, margin 0.03): the walls reach the cap and are
    # all negative, while the objects (at most unit height) stay positive
    capped = _service(bundle, cut_height=1.05 - 0.03)
    assert capped.score(objects, valid).positive.all()
    assert not capped.score(walls, np.ones((8, K), bool)).positive.any()


def test_trained_prior_batched_equals_per_container(trained):
    bundle, _, store = trained
    objects = _objects(store, np.random.default_rng(1))
    valid = np.ones((len(objects), K), bool)
    service = _service(bundle)
    batched = service.score(objects, valid)
    for i in range(len(objects)):
        one = service.score(objects[i:i + 1], valid[i:i + 1])
        # bit for bit: no container's verdict depends on the containers scored with it
        assert one.positive[0] == batched.positive[i]
        assert one.chamfer[0] == batched.chamfer[i]
        assert np.array_equal(one.mask[0], batched.mask[i])
