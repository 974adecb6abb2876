"""The interactive 3D views (src/data/viewer.py): pages and index from `python -m src.segment`, the
`python -m src.data show` view, and one page drawn in a real headless browser (Debian's chromium)."""
import re
import shutil
import subprocess
from types import SimpleNamespace

import numpy as np
import pytest
import torch
from matplotlib.image import imread

from segmentation.build import build_model
from segmentation.bundle import write_seg_bundle
from src.core.config import load_config
from src.core.errors import GrabsError
from src.data.__main__ import main as data_main
from src.data.palette import instance_colors
from src.data.scene import Scene, save_scene
from src.data.viewer import PLOTLY_JS, subsample, write_view
from src.segment import main as segment_main

N_OBJECTS = 6


def synthetic_scene(scene_id: str) -> Scene:
    """A floor of 3000 points and N_OBJECTS well-separated blobs of 600 points each, labelled."""
    rng = np.random.default_rng(0)
    points, instance = [rng.uniform([0, 0, 0], [6, 4, 0.02], (3000, 3))], [np.zeros(3000, np.int32)]
    for k in range(N_OBJECTS):
        centre = np.array([1 + 2 * (k % 3), 1 + 2 * (k // 3), 0.5])
        points.append(centre + rng.uniform(-0.45, 0.45, (600, 3)))
        instance.append(np.full(600, k + 1, np.int32))
    instance = np.concatenate(instance)
    return Scene(scene_id, np.concatenate(points).astype(np.float32), instance, (instance > 0).astype(np.int32))


@pytest.fixture(scope="module")
def env(tmp_path_factory):
    """One labelled and one unlabelled scene segmented by an untrained smoke-size bundle."""
    root = tmp_path_factory.mktemp("viewer")
    cfg = load_config(["experiment=smoke", f"data.cache_dir={root / 'cache'}"])
    torch.manual_seed(0)
    ckpt = write_seg_bundle(root / "seg.pt", cfg, build_model(cfg.seg, cfg.data), "gt")
    scene = synthetic_scene("room_a")
    save_scene(scene, root / "room_a.npz")
    np.savez(root / "scan_b.npz", points=scene.points[::2])
    out = root / "out"
    code = segment_main([str(root / "room_a.npz"), str(root / "scan_b.npz"), "--ckpt", str(ckpt), "--out", str(out),
                         "--no-progress"])
    return SimpleNamespace(root=root, out=out, code=code, scene=scene)


def _page(path) -> str:
    """A page's text with JSON's \\uXXXX escapes decoded (plotly escapes non-ASCII unless orjson is installed)."""
    return re.sub(r"\\u([0-9a-fA-F]{4})", lambda m: chr(int(m.group(1), 16)), path.read_text())


def test_segment_writes_a_page_per_scene_and_an_index(env):
    assert env.code == 0
    assert (env.out / PLOTLY_JS).stat().st_size > 1_000_000              # one offline copy of plotly.js
    for sid in ("room_a", "scan_b"):
        page = _page(env.out / f"{sid}.html")
        assert '<script charset="utf-8" src="plotly.min.js"></script>' in page and "cdn.plot.ly" not in page
        assert re.search(r'"name":"1 · score [0-9.]+ · [0-9]+ pts"', page)   # legend: id, score, point count
        assert "Showing all" in page and len(page) < 1_000_000
    assert "ground truth" in (env.out / "room_a.html").read_text()
    assert "ground truth" not in (env.out / "scan_b.html").read_text()
    index = (env.out / "index.html").read_text()
    rows = {m[0]: m[1] for m in re.findall(r'<tr><td><a href="(\w+)\.html">\w+</a></td>(.*?)</tr>', index)}
    assert set(rows) == {"room_a", "scan_b"}
    cells = re.findall(r"<td>(.*?)</td>", rows["room_a"])
    assert len(cells) == 5 and all(re.fullmatch(r"\d+\.\d", c) for c in cells[2:])   # points, masks, AP, AP50, AP25
    assert re.findall(r"<td>(.*?)</td>", rows["scan_b"])[2:] == ["", "", ""]            # unlabelled: no AP


def test_show_writes_the_view_beside_the_png(env, capsys):
    assert data_main(["show", str(env.root / "room_a.npz"), "--out", str(env.root / "show" / "room.png")]) == 0
    assert (env.root / "show" / "room.html").is_file() and (env.root / "show" / PLOTLY_JS).is_file()
    assert "room.html" in capsys.readouterr().out


def test_large_scenes_are_subsampled_deterministically(tmp_path):
    assert np.array_equal(subsample(1000, 100), subsample(1000, 100)) and len(np.unique(subsample(1000, 100))) == 100
    assert np.array_equal(subsample(50, 100), np.arange(50))
    points = np.random.default_rng(0).normal(size=(70_000, 3)).astype(np.float32)
    ids = (np.arange(70_000) % 3).astype(np.int32)
    page = _page(write_view(points, [("instances", ids)], tmp_path / "big.html"))
    assert "60,000 of 70,000 points (a fixed random subsample" in page
    assert '"name":"1 · 23333 pts"' in page                                     # counts over all points


def test_bad_input_is_one_line_error(tmp_path):
    with pytest.raises(GrabsError, match="instance ids of shape"):
        write_view(np.zeros((5, 3)), [("prediction", np.zeros(4, np.int32))], tmp_path / "x.html")


def chromium(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run(["chromium", "--headless=new", "--no-sandbox", "--disable-gpu", "--enable-unsafe-swiftshader",
                           "--window-size=800,600", "--virtual-time-budget=10000", *args],
                          capture_output=True, text=True, timeout=90)


@pytest.mark.slow
@pytest.mark.skipif(shutil.which("chromium") is None, reason="chromium is not installed (scripts/setup.sh installs it)")
def test_page_draws_in_a_headless_browser(env, tmp_path):
    shot = tmp_path / "shot.png"
    dom = chromium("--dump-dom", f"--screenshot={shot}", (env.out / "room_a.html").resolve().as_uri()).stdout
    body = re.search(r"<body[^>]*>", dom)      # the page's scripts mark <body> once drawn, and on any error
    assert body and 'data-viewer="ready"' in body[0] and "data-errors" not in body[0], body
    rgb = imread(shot)[..., :3] * 255
    palette = np.unique(np.round(instance_colors(np.arange(1, 19)) * 255), axis=0)
    palette = palette[np.ptp(palette, axis=1) > 60]    # saturated ones: greys match anti-aliased text
    # a colour counts where it covers more pixels than its legend swatches do, so where points are drawn
    drawn = [c for c in palette if (np.abs(rgb - c).max(-1) < 25).sum() > 400]
    assert len(drawn) >= N_OBJECTS - 1, len(drawn)       # the ground truth's objects, at least
