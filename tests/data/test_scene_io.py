import subprocess
import sys

import numpy as np
import pytest

from src.data.scene import Scene, load_scene, save_scene
from src.core.errors import GrabsError


def _scene(n=50):
    pts = np.random.default_rng(0).normal(size=(n, 3))
    return Scene("s0", pts, np.arange(n) % 3, np.arange(n) % 2, superpoints=np.arange(n) // 5,
                 class_names={0: "background", 1: "chair"}, meta={"seed": 3})


def test_round_trip(tmp_path):
    s = _scene()
    save_scene(s, tmp_path / "a.npz")
    back = load_scene(tmp_path / "a.npz")
    assert np.array_equal(back.points, s.points) and np.array_equal(back.instance, s.instance)
    assert np.array_equal(back.superpoints, s.superpoints)
    assert back.meta == {"seed": 3} and back.class_names == {0: "background", 1: "chair"} and back.scene_id == "s0"


@pytest.mark.parametrize("points, message", [
    (np.zeros((0, 3)), "empty"),
    (np.array([[0.0, np.nan, 1.0], [0, 0, 0]]), "NaN or infinite"),
    (np.zeros((5, 2)), "expected (N, 3)"),
])
def test_bad_point_clouds(points, message):
    with pytest.raises(GrabsError, match=message.replace("(", r"\(").replace(")", r"\)")):
        Scene("bad", points, np.zeros(len(points)), np.zeros(len(points)))


def test_label_shape_mismatch():
    with pytest.raises(GrabsError, match="instance has shape"):
        Scene("bad", np.zeros((4, 3)), np.zeros(3), np.zeros(4))


def test_missing_corrupt_and_incomplete_files(tmp_path):
    with pytest.raises(GrabsError, match="not found"):
        load_scene(tmp_path / "nope.npz")
    (tmp_path / "corrupt.npz").write_bytes(b"PK\x03\x04garbage")
    with pytest.raises(GrabsError, match="not a readable"):
        load_scene(tmp_path / "corrupt.npz")
    np.savez(tmp_path / "partial.npz", points=np.zeros((3, 3), np.float32))
    with pytest.raises(GrabsError, match="missing array"):
        load_scene(tmp_path / "partial.npz")
    np.savez(tmp_path / "nan.npz", points=np.full((3, 3), np.nan, np.float32), instance=np.zeros(3), semantic=np.zeros(3))
    with pytest.raises(GrabsError, match="NaN"):
        load_scene(tmp_path / "nan.npz")


def test_show_cli_errors_cleanly(tmp_path):
    (tmp_path / "corrupt.npz").write_bytes(b"junk")
    out = subprocess.run([sys.executable, "-m", "src.data", "show", str(tmp_path / "corrupt.npz"), "--out",
                          str(tmp_path / "x.png")], capture_output=True, text=True)
    assert out.returncode == 2
    assert out.stderr.startswith("error: ") and len(out.stderr.strip().splitlines()) == 1
    assert not (tmp_path / "x.png").exists()
