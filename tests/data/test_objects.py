import numpy as np
import pytest

from src.data.clutter import add_clutter
from src.geometry.mesh_extraction import grid_points, mesh_from_sdf
from src.data.object_store import ObjectKey, ObjectStore, make_shape
from src.data.partial_views import ViewRenderer, partial_point_cloud
from src.data.procedural_classes import CATEGORY_IDS, GENERATORS
from src.core.errors import GrabsError


@pytest.mark.parametrize("category", list(GENERATORS))
def test_objects_are_canonical_and_exact(category, rng):
    shape = make_shape(0, ObjectKey(category, "train", 3))
    pts, nrm = shape.sample_surface(20000, rng)
    lo, hi = pts.min(axis=0), pts.max(axis=0)
    assert (hi - lo).max() == pytest.approx(1.0, abs=0.01)  # largest side 1
    assert np.allclose((lo + hi) / 2, 0.0, atol=0.01)  # centred
    assert np.abs(shape.sdf(pts)).max() < 1e-6  # samples lie on the union's surface
    assert (shape.sdf(pts + 2e-3 * nrm) > 0).mean() > 0.97  # and on its outside
    assert shape.surface_area() > 0


@pytest.mark.parametrize("category", list(GENERATORS))
def test_classes_have_structural_variants(category):
    variants = {GENERATORS[category](np.random.default_rng(s)).variant for s in range(40)}
    assert len(variants) >= 3, variants


def test_objects_are_deterministic_and_splits_disjoint(rng):
    a = make_shape(0, ObjectKey("chair", "train", 7))
    b = make_shape(0, ObjectKey("chair", "train", 7))
    q = rng.uniform(-0.6, 0.6, size=(500, 3))
    assert np.array_equal(a.sdf(q), b.sdf(q))
    others = [make_shape(0, ObjectKey("chair", s, 7)) for s in ("val", "test")] + [make_shape(1, ObjectKey("chair", "train", 7))]
    for other in others:
        assert not np.allclose(a.sdf(q), other.sdf(q))


def test_mesh_grid_is_exact():
    pts, spacing = grid_points(5, 1.0)
    assert spacing == 0.5
    assert np.array_equal(np.unique(pts[:, 0]), [-1.0, -0.5, 0.0, 0.5, 1.0])
    # marching cubes of a sphere: vertices on the sphere up to the linear interpolation error
    mesh = mesh_from_sdf(lambda p: np.linalg.norm(p, axis=1) - 0.4, resolution=33, extent=0.5)
    radius = np.linalg.norm(mesh.vertices, axis=1)
    assert np.abs(radius - 0.4).max() < 0.01
    assert mesh.is_watertight and mesh.volume == pytest.approx(4 / 3 * np.pi * 0.4**3, rel=0.03)
    with pytest.raises(ValueError):
        mesh_from_sdf(lambda p: np.ones(len(p)), resolution=8)


def test_object_mesh_follows_the_sdf():
    shape = make_shape(0, ObjectKey("cabinet", "train", 1))
    mesh = shape.mesh(48)
    spacing = 1.1 / 47
    assert np.abs(shape.sdf(mesh.vertices)).max() < spacing
    assert mesh.volume > 0


def test_store_samples_and_cache(tmp_path, smoke_cfg):
    store = ObjectStore(smoke_cfg.data, 0, tmp_path)
    key = ObjectKey("sofa", "train", 1)
    s = store.samples(key)
    oc = smoke_cfg.data.objects
    assert s.surface.shape == (oc.n_surface, 3) and s.normals.shape == (oc.n_surface, 3)
    assert s.near_points.shape == (oc.n_near, 3) and np.abs(s.near_sdf).max() <= oc.near_band
    assert np.abs(s.uniform_points).max() <= oc.uniform_extent
    assert np.allclose(store.shape(key).sdf(s.uniform_points[:50]), s.uniform_sdf[:50], atol=1e-5)
    path = store.cache_path(key)
    assert path.exists()
    again = store.samples(key)
    assert np.array_equal(again.surface, s.surface)
    # a changed parameter gives a different cache entry; a corrupt entry is regenerated
    from src.core.config import load_config

    other = ObjectStore(load_config(["experiment=smoke", "data.objects.n_surface=1500"]).data, 0, tmp_path)
    assert other.cache_path(key) != path
    path.write_bytes(b"not an npz")
    assert np.array_equal(store.samples(key).surface, s.surface)


def test_store_rejects_bad_keys(smoke_cfg):
    store = ObjectStore(smoke_cfg.data, 0)
    with pytest.raises(GrabsError, match="unknown category 'lamp'"):
        store.shape(ObjectKey("lamp", "train", 0))
    with pytest.raises(GrabsError, match="outside the test pool"):
        store.shape(ObjectKey("chair", "test", 99))


def test_partial_views_are_partial_and_on_surface(smoke_cfg, rng):
    store = ObjectStore(smoke_cfg.data, 0)
    key = ObjectKey("chair", "train", 0)
    s, shape = store.samples(key), store.shape(key)
    renderer = ViewRenderer(s.mesh_vertices, s.mesh_faces)
    one = partial_point_cloud(renderer, rng, 512, 1, 1, 32, 50.0, (1.6, 2.4))
    many = partial_point_cloud(renderer, rng, 512, 12, 12, 32, 50.0, (1.6, 2.4))
    assert one.shape == many.shape == (512, 3)
    assert np.abs(shape.sdf(one)).max() < 0.02  # on the (meshed) surface
    from scipy.spatial import cKDTree

    # a single view covers less of the object than twelve
    def coverage(cloud):
        return (cKDTree(cloud).query(s.surface)[0] < 0.05).mean()
    assert coverage(one) < coverage(many)


def test_clutter_keeps_size_and_marks_added_points(smoke_cfg, rng):
    store = ObjectStore(smoke_cfg.data, 0)
    obj = store.samples(ObjectKey("chair", "train", 0)).surface[:1024]
    others = [store.samples(ObjectKey("sofa", "train", i)).surface for i in range(2)]
    cfg = smoke_cfg.data.objects.clutter
    fractions = []
    for _ in range(30):
        pts, is_object = add_clutter(obj, rng, others, cfg)
        assert pts.shape == (1024, 3) and is_object.shape == (1024,)
        fractions.append(1 - is_object.mean())
    assert max(fractions) > 0.1 and min(fractions) == 0.0 or min(fractions) < 0.05
    assert max(fractions) <= cfg.max_fragment_ratio + 0.25 + 1e-6


def test_cut_observes_one_side_of_a_vertical_plane(smoke_cfg, rng):
    from omegaconf import OmegaConf

    store = ObjectStore(smoke_cfg.data, 0)
    obj = store.samples(ObjectKey("sofa", "train", 0)).surface[:1024]
    assert smoke_cfg.data.objects.clutter.p_cut == 0.0  # the paper's clutter has no cut
    cfg = OmegaConf.merge(smoke_cfg.data.objects.clutter, {"p_cut": 1.0, "cut_keep": [0.5, 0.5], "p_holes": 0.0,
                                                            "p_fragments": 0.0, "p_plane": 0.0, "noise_std": 0.0})
    for _ in range(5):
        pts, is_object = add_clutter(obj, rng, [], cfg)
        assert pts.shape == (1024, 3) and is_object.all()
        rows = {tuple(p) for p in pts}
        assert rows <= {tuple(p) for p in obj.astype(np.float32)}          # only observed object points
        assert 0.4 * len(obj) < len(rows) <= 0.5 * len(obj) + 1            # from half of them
        # and that half is one side of a vertical plane: some horizontal direction separates it
        angles = np.linspace(0, np.pi * 2, 720, endpoint=False)
        dirs = np.stack([np.cos(angles), np.sin(angles)], 1)
        kept = np.array(sorted(rows))
        gap = [(obj[:, :2] @ d > (kept[:, :2] @ d).max() + 1e-6).mean() for d in dirs]
        assert max(gap) > 0.45


def test_furniture_classes_follow_the_six_and_have_their_sizes():
    from src.data.procedural_furniture import FURNITURE_GENERATORS

    assert list(CATEGORY_IDS)[:6] == ["chair", "sofa", "telephone", "airplane", "rifle", "cabinet"]
    assert [CATEGORY_IDS[c] for c in FURNITURE_GENERATORS] == list(range(7, 7 + len(FURNITURE_GENERATORS)))
    # proportions of the normalised shapes: a bed is longest front to back and low, a bookshelf shallow,
    # a table's top spans its footprint
    for seed in range(8):
        size = lambda c: np.subtract(*GENERATORS[c](np.random.default_rng(seed))._raw_aabb(np.eye(3))[::-1])
        bed, shelf, table = size("bed"), size("bookshelf"), size("table")
        assert bed[1] == pytest.approx(1.0, abs=0.05) and bed[2] < 0.75
        assert shelf[1] < 0.5 and table[:2].max() == pytest.approx(table.max(), abs=0.35)
