"""grabs: GrabS (ICLR 2025) — unsupervised 3D object segmentation with a generative embodied agent.

`from src import segment, segment_files, Segmentation` is the Python API (src/api.py); it is
imported on first use, so `import src` loads neither torch nor the networks.
"""
from __future__ import annotations

from typing import Any

API = ("segment", "segment_files", "Segmentation", "load_model")


def __getattr__(name: str) -> Any:
    if name in API:
        import src.api as api

        return getattr(api, name)
    raise AttributeError(f"module 'src' has no attribute {name!r}")


def __dir__() -> list[str]:
    return sorted([*globals(), *API])
