"""The wheel: built from the sources, installed (not editable) into a folder, it carries configs/ and the
shipped model and segments the example room from another working directory."""
import os
import shutil
import subprocess
import sys
import zipfile
from pathlib import Path

import numpy as np
import pytest
import trimesh

ROOT = Path(__file__).resolve().parents[1]
# what a build reads: the packages, the build files, configs/ and the one shipped model setup.py packs
BUILD_INPUTS = ("pyproject.toml", "setup.py", "README.md", "configs", "src", "envs", "policies", "priors",
                "segmentation", "weights/seg_synthetic.pt")


def run(cmd, cwd, env=None):
    done = subprocess.run(cmd, cwd=cwd, env=env, capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, f"{' '.join(map(str, cmd))}\n{done.stdout[-2000:]}\n{done.stderr[-2000:]}"
    return done.stdout


@pytest.fixture(scope="module")
def installed(tmp_path_factory):
    """The wheel (built from a copy of the sources, so the checkout gets no build/ folder) installed
    with `pip install --no-deps --target`; the dependencies are this interpreter's."""
    root = tmp_path_factory.mktemp("wheel")
    tree = root / "tree"
    for name in BUILD_INPUTS:
        source, dest = ROOT / name, tree / name
        dest.parent.mkdir(parents=True, exist_ok=True)
        if source.is_dir():
            shutil.copytree(source, dest, ignore=shutil.ignore_patterns("__pycache__", "*.pyc"))
        else:
            shutil.copy2(source, dest)
    # no build isolation: the build uses this environment's setuptools, so it needs no network
    run([sys.executable, "-m", "pip", "wheel", str(tree), "--no-deps", "--no-build-isolation", "-q",
         "-w", str(root / "dist")], cwd=root)
    wheel = next((root / "dist").glob("grabs-*.whl"))
    run([sys.executable, "-m", "pip", "install", "--no-deps", "-q", "--target", str(root / "site"), str(wheel)],
        cwd=root)
    work = root / "work"
    work.mkdir()
    env = {**os.environ, "PYTHONPATH": str(root / "site")}
    return wheel, root / "site", work, env


@pytest.mark.slow
def test_the_wheel_carries_configs_and_the_shipped_model(installed):
    wheel, site, work, env = installed
    names = set(zipfile.ZipFile(wheel).namelist())
    configs = {p.relative_to(ROOT).as_posix() for p in (ROOT / "configs").rglob("*.yaml")}
    assert {f"src/_shipped/{c}" for c in configs} <= names
    assert "src/_shipped/weights/seg_synthetic.pt" in names and "src/api.py" in names
    out = run([sys.executable, "-c", "import src, src.core.config as c; print(src.__file__); print(c.CONFIG_DIR); "
               "print(c.load_config(['experiment=smoke']).choices.experiment)"], cwd=work, env=env).split()
    assert all(Path(p).is_relative_to(site) for p in out[:2]) and out[2] == "smoke"


@pytest.mark.slow
def test_the_installed_package_segments_the_example_room(installed):
    _, site, work, env = installed
    out = run([sys.executable, "-m", "src.segment", str(ROOT / "examples" / "synthetic_room.npz"), "--out", "out",
               "--no-progress", "--no-pictures"], cwd=work, env=env)
    assert "segmented 1 of 1" in out
    with np.load(work / "out" / "synthetic_room.npz") as z:
        masks, scores, instance = z["masks"], z["scores"], z["instance"]
    assert masks.shape == (len(scores), 20000) and len(scores) > 0
    vertex = trimesh.load(work / "out" / "synthetic_room.ply", process=False).metadata["_ply_raw"]["vertex"]["data"]
    assert np.array_equal(vertex["instance"], instance) and 0 < instance.max() <= len(scores)
