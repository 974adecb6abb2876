"""Build hook: a wheel carries the repository's top-level `configs/` and the shipped segmentation
model as data of the `src` package, under `src/_shipped/` (`src/core/config.py` looks there first).

The repository keeps `configs/` and `weights/` at the top; setuptools' package data covers only files
inside package folders, so `build_py` copies these in. Editable installs read the repository itself.
"""
from pathlib import Path

from setuptools import setup
from setuptools.command.build_py import build_py

ROOT = Path(__file__).resolve().parent
SHIPPED = "src/_shipped"
# the shipped segmentation bundle (about 5 MB) is the API's and the CLI's default model; the priors
# (tens of MB) stay in the repository
WEIGHTS = ("weights/seg_synthetic.pt",)


class BuildPyWithShipped(build_py):
    def run(self) -> None:
        super().run()
        if self.editable_mode:
            return
        target = Path(self.build_lib) / SHIPPED
        for config in sorted((ROOT / "configs").rglob("*.yaml")):
            self._copy(config, target / config.relative_to(ROOT))
        for weight in WEIGHTS:
            if (ROOT / weight).is_file():
                self._copy(ROOT / weight, target / weight)

    def _copy(self, source: Path, dest: Path) -> None:
        self.mkpath(str(dest.parent))
        self.copy_file(str(source), str(dest))


setup(cmdclass={"build_py": BuildPyWithShipped})
